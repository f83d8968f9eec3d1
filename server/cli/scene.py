"""`navstudy bench scene`: the participant scene timed in a real browser."""

from __future__ import annotations

from typing import Annotated

import typer

from ._app import JSON_OPT, bench_app, emit


@bench_app.command("scene")
def bench_scene(
    json: Annotated[bool, JSON_OPT] = False,
    demos: Annotated[int, typer.Option(min=1, help="kept demos per scenario")] = 3,
) -> None:
    """Invite link to first drawable frame, Keep to "Saved", and a hurried participant's whole
    demonstration session at real replay speed against the consent's 20 minutes."""
    from server.scene.bench import bench_scene as run

    r = run(demos_per_scenario=demos)
    if json:
        emit(r)
        return
    h = r["hurried_session"]
    print(f"invite -> first drawable frame {r['invite_to_first_drawable_s']} s; Keep -> Saved "
          f"median {r['keep_to_saved_s']['median']} s (max {r['keep_to_saved_s']['max']} s); "
          f"hurried participant: {h['demos_kept']} demos in {h['total_s'] / 60:.1f} min "
          f"(promise {h['promise_s'] / 60:.0f} min; replays at real speed alone would take "
          f"{h['replays_at_real_speed_would_take_s'] / 60:.1f} min)")
