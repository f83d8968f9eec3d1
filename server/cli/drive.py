"""``navstudy drive``: run an exported policy on a real robot from tracked poses (JSON lines)."""

from __future__ import annotations

import sys
from pathlib import Path
from typing import Annotated

import typer

from ._app import CLIError, app, note, user_errors
from .planners import floats


@app.command()
def drive(
    policy_dir: Annotated[Path, typer.Argument(help="a finished training's directory (its "
                                                    "policy.ts), or the file itself")],
    layout: Annotated[str, typer.Option(help="the layout the robot drives in (room)")],
    scenario: Annotated[int | None, typer.Option(help="drive to this scenario's goal")] = None,
    goal: Annotated[str | None, typer.Option(metavar="X,Y", help="or to this goal (m)")] = None,
    stale_ms: Annotated[float, typer.Option(help="stop on a pose older than this (ms)")] = 500.0,
) -> int:
    """Read robot and person poses as JSON lines on stdin, write (v, omega) at 5 Hz on stdout.

    Stops the robot and ends on bad or stale input, at the goal, on contact and at the end of
    the input; the exit code says which (docs/drive.md).
    """
    import numpy as np

    from sim.layout import get_layout
    from sim.sensing import obs_dim
    from trainer.drive import Driver, run
    from trainer.export import TORCHSCRIPT, load_torchscript_policy

    if (scenario is None) == (goal is None):
        raise CLIError("give exactly one of --scenario I and --goal X,Y")
    if not stale_ms > 0:
        raise CLIError(f"--stale-ms: must be positive, got {stale_ms:g}")
    lay = get_layout(layout)
    target = floats(goal, 2, "--goal") if goal is not None else list(
        lay.scenario(scenario).goal)
    path = policy_dir / TORCHSCRIPT if policy_dir.is_dir() else policy_dir
    if not path.exists():
        raise CLIError(f"{policy_dir}: no exported policy ({TORCHSCRIPT}) there")
    policy = user_errors(load_torchscript_policy, path, prefix=f"{path}: ",
                         errors=(RuntimeError, ValueError))
    driver = Driver(policy, lay, target, stale_ms=stale_ms)
    dim = obs_dim(lay)
    try:
        out = np.asarray(policy(np.zeros((1, dim), np.float32)))
    except RuntimeError:
        raise CLIError(f"{path}: the policy does not take layout {layout!r}'s observation "
                       f"({dim} values)") from None
    if out.shape != (1, 2):
        raise CLIError(f"{path}: the policy returns {out.shape}, not one (v, omega)")
    note(f"driving to ({target[0]:.2f}, {target[1]:.2f}) in {layout}; stale after "
         f"{stale_ms:g} ms")
    code = run(driver, sys.stdin, sys.stdout)
    if code:
        raise typer.Exit(code)
    return 0
