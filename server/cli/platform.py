"""Platform commands: ``serve``, ``worker``, ``db``, ``experimenter`` and ``bench api``."""

from __future__ import annotations

import sys
from pathlib import Path
from typing import Annotated

import typer

from ._app import (
    JSON_OPT,
    CLIError,
    app,
    bench_app,
    db_app,
    deprecated,
    emit,
    experimenter_app,
    workers_count,
)


@db_app.command("upgrade")
def db_upgrade() -> None:
    """Migrate the database to the newest schema."""
    from server.migrate import upgrade
    from server.settings import get_settings

    url = get_settings().db_url
    upgrade(url)
    print(f"database at head: {url}")


@db_app.command("backup")
def db_backup(
    path: Annotated[Path, typer.Argument(help="the backup file to write")],
    json: Annotated[bool, JSON_OPT] = False,
) -> None:
    """Copy the database while it is in use (SQLite backup API; pg_dump for PostgreSQL)."""
    from server.errors import AppError
    from server.services.backup import backup
    from server.settings import get_settings

    try:
        r = backup(get_settings(), path)
    except AppError as err:
        raise CLIError(err.message) from None
    if json:
        emit(r)
        return
    print(f"backup of the database ({r['kind']}, {r['bytes']} bytes) written to {r['backup']}")


@db_app.command("restore")
def db_restore(
    path: Annotated[Path, typer.Argument(help="a file `navstudy db backup` wrote")],
    yes: Annotated[bool, typer.Option(
        "--yes", help="replace the database (stop the server and workers first)")] = False,
    json: Annotated[bool, JSON_OPT] = False,
) -> None:
    """Replace the database with a backup; withdrawals recorded since are applied again."""
    from server.errors import AppError
    from server.services.backup import restore
    from server.settings import get_settings

    settings = get_settings()
    if not yes:
        raise CLIError(f"restore replaces the database at {settings.db_url}; stop the server "
                       "and the workers, then run again with --yes")
    try:
        r = restore(settings, path)
    except AppError as err:
        raise CLIError(err.message) from None
    if json:
        emit(r)
        return
    print(f"restored {r['restored']}; withdrawals applied again: {r['withdrawals_reapplied']}")


@experimenter_app.command("create")
def experimenter_create(
    name: str,
    password: Annotated[str | None, typer.Option(help="instead of reading it from stdin")]
    = None,
) -> None:
    """Create an experimenter (password from stdin)."""
    import getpass

    from server.db import session_scope
    from server.errors import AppError
    from server.migrate import upgrade
    from server.services.accounts import create_experimenter
    from server.settings import get_settings

    if password is None:
        password = (getpass.getpass("password: ") if sys.stdin.isatty()
                    else sys.stdin.readline().rstrip("\n"))
    settings = get_settings()
    upgrade(settings.db_url)
    try:
        with session_scope(settings.db_url) as db:
            exp = create_experimenter(db, username=name, password=password)
    except AppError as err:
        raise CLIError(err.message) from None
    print(f"experimenter {exp.username!r} created (id {exp.id})")


@app.command()
def worker(
    threads: Annotated[int, typer.Option(min=1, help="torch threads")] = 1,
    create_db: Annotated[bool, typer.Option(
        "--create-db", help="create the database if it is missing (otherwise a missing or "
                            "replaced database is refused, as by `navstudy serve`)")] = False,
) -> None:
    """Run a training-queue consumer."""
    from server.migrate import upgrade
    from server.settings import get_settings
    from server.startup import MissingDatabase, require_database
    from server.worker import DATABASE_GONE, DatabaseGone, run_consumer

    settings = get_settings()
    try:
        require_database(settings.db_url, create=create_db or settings.create_db)
    except MissingDatabase as err:
        print(f"navstudy worker: {err}", file=sys.stderr, flush=True)
        raise typer.Exit(1) from None
    import torch  # after the check: a refusal comes at once

    upgrade(settings.db_url)
    torch.set_num_threads(threads)  # one thread per worker process uses cores best
    print(f"navstudy worker: queue {settings.redis_url or settings.queue_path}", flush=True)
    try:
        run_consumer(settings, workers=1)
    except DatabaseGone as err:
        print(f"navstudy worker: stopped: {err}", file=sys.stderr, flush=True)
        raise typer.Exit(DATABASE_GONE) from None


@app.command()
def serve(
    host: str = "127.0.0.1",
    port: int = 8000,
    scene_port: int = 8080,
    scene_host: Annotated[str, typer.Option(
        help="the participant scene's address (0.0.0.0 in a container)")] = "127.0.0.1",
    workers: Annotated[str, typer.Option(
        help="embedded worker processes, one torch thread each (0: none; auto: one per core, "
             "for a machine that trains)")] = "1",
    sample: Annotated[bool, typer.Option(
        "--sample", help="create the sample study for newcomers and print its logins")] = False,
    demo: Annotated[bool, typer.Option("--demo", hidden=True)] = False,
    create_db: Annotated[bool, typer.Option(
        "--create-db", help="create the database if it is missing (otherwise a missing "
                            "database is refused: it may be a deleted data directory)")] = False,
) -> None:
    """API + dashboard + embedded workers + the participant scene."""
    from server.serve import serve as run

    n = workers_count(workers)
    if demo:
        deprecated("serve --demo", "serve --sample")
    raise typer.Exit(run(host=host, port=port, scene_port=scene_port, workers=n,
                         sample=sample or demo, create_db=create_db, scene_host=scene_host))


@bench_app.command("api")
def bench_api(
    json: Annotated[bool, JSON_OPT] = False,
    participants: Annotated[int, typer.Option(min=1)] = 24,
    strokes: Annotated[int, typer.Option(min=1)] = 10,
    think: Annotated[float, typer.Option(
        min=0.0, help="mean seconds between a participant's strokes (0: back to back)")] = 1.0,
    baseline: Annotated[bool, typer.Option(
        help="first run the same load with processing in the request threads")] = True,
    processes: Annotated[int | None, typer.Option(
        min=1, help="stroke-processing processes (default: cores - 1, at least 1)")] = None,
) -> None:
    """Concurrent participants submitting strokes over HTTP, /healthz probed meanwhile."""
    from server.bench_api import bench_api as bench

    r = bench(participants=participants, strokes=strokes, think_s=think, baseline=baseline,
              processes=processes)
    if json:
        emit(r)
        return
    print(f"{r['participants']} participants x {r['strokes_each']} strokes, think {r['think_s']}"
          f" s; target p99 <= {r['target_p99_ms']:.0f} ms: "
          f"{'met' if r['target_met'] else 'NOT met'}")
    for name, run in r["runs"].items():
        ex, hz = run["latency_excluding_processing_ms"], run["healthz_ms"]
        print(f"  {name}: {run['requests']} requests, {run['errors']} errors, "
              f"{run['requests_per_s']} req/s; latency p50 {run['latency_ms']['p50']} ms, p99 "
              f"{run['latency_ms']['p99']} ms; excluding processing p50 {ex['p50']} ms, p99 "
              f"{ex['p99']} ms; /healthz p50 {hz['p50']} ms, p99 {hz['p99']} ms")
        alone, ratio = run["unloaded_ms"], run["p99_over_unloaded"]
        print(f"    one request alone first: excluding processing "
              f"{alone['latency_excluding_processing_p50']} ms, /healthz "
              f"{alone['healthz_p50']} ms; p99 under load / alone: "
              f"{ratio['latency_excluding_processing']}x, /healthz {ratio['healthz']}x")
