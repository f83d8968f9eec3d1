"""The ``navstudy`` command line (Typer), one module per command group.

- :mod:`.layouts`: ``layouts``, ``render-layouts``, ``bench env`` (the world)
- :mod:`.demonstrations`: ``process-demo``, ``personas``, ``demoset``, ``bench demos``
- :mod:`.training`: ``train``, ``train-many``, ``fidelity``, ``bench train``
- :mod:`.planners`: ``rollout``, ``compare``, ``bench planners`` (the baselines)
- :mod:`.analysis`: ``analyze``, ``export`` (statistics and exports of a study)
- :mod:`.drive`: ``drive`` (the own policy on the real robot, JSON lines)
- :mod:`.platform`: ``serve``, ``worker``, ``db``, ``experimenter``, ``bench api``

:func:`main` runs it: a user's mistake is ``navstudy: error: ...`` on stderr with exit code 2,
never a traceback.
"""

from __future__ import annotations

import sys
from collections.abc import Sequence

import typer

# importing a command group registers its commands on ``app``
from . import (  # noqa: F401
    analysis,
    dashboard,
    demonstrations,
    drive,
    layouts,
    planners,
    platform,
    scene,
    training,
)
from ._app import CLIError, app

__all__ = ["CLIError", "app", "main"]


def main(argv: Sequence[str] | None = None) -> int:
    """Run the command line on ``argv`` (default: ``sys.argv[1:]``); returns the exit code,
    or raises ``SystemExit(2)`` for a usage error or a user's mistake."""
    from sim.layout import LayoutError

    args = list(sys.argv[1:] if argv is None else argv)
    try:
        code = app(args=args, prog_name="navstudy", standalone_mode=False)
    except typer.Abort:
        print("aborted", file=sys.stderr)
        raise SystemExit(1) from None
    except typer.TyperException as err:  # usage errors: bad options, missing arguments
        show = getattr(err, "show", None)  # Click's usage errors print their usage line
        if show is not None:
            show(file=sys.stderr)
        else:
            print(f"navstudy: error: {err.format_message()}", file=sys.stderr)
        raise SystemExit(err.exit_code) from None
    except (CLIError, LayoutError) as err:
        print(f"navstudy: error: {err}", file=sys.stderr)
        raise SystemExit(2) from None
    return code if isinstance(code, int) else 0
