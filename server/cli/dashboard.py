"""Dashboard commands: ``bench dashboard`` and ``experimenter admin``."""

from __future__ import annotations

from typing import Annotated

import typer

from ._app import JSON_OPT, CLIError, bench_app, emit, experimenter_app


@bench_app.command("dashboard")
def bench_dashboard(
    json: Annotated[bool, JSON_OPT] = False,
    participants: Annotated[int, typer.Option(min=2)] = 24,
    requests: Annotated[int, typer.Option(min=20)] = 40,
) -> None:
    """p50/p95 of the study overview (24 participants, 48 jobs, their demos)."""
    from server.dashboard.bench import bench_dashboard as bench

    r = bench(participants=participants, requests=requests)
    if json:
        emit(r)
        return
    for name in ("overview", "grid"):
        print(f"{name}: p50 {r[name]['p50_ms']} ms, p95 {r[name]['p95_ms']} ms "
              f"({r[name]['rows']} rows, {r['jobs']} jobs, {r['demos']} demos)")


@experimenter_app.command("admin")
def experimenter_admin(
    name: str,
    revoke: Annotated[bool, typer.Option("--revoke", help="take the admin role away")] = False,
) -> None:
    """Make an account an admin (accounts, every study), or --revoke it."""
    from server.db import session_scope
    from server.errors import AppError
    from server.migrate import upgrade
    from server.services.membership import set_admin
    from server.settings import get_settings

    settings = get_settings()
    upgrade(settings.db_url)
    try:
        with session_scope(settings.db_url) as db:
            set_admin(db, username=name, admin=not revoke)
    except AppError as err:
        raise CLIError(err.message) from None
    print(f"experimenter {name!r} is {'no longer ' if revoke else ''}an admin")
