"""One episode of any controller in a participant's scenario, computed on request, not stored.

The result is the dict of :mod:`sim.planners.episode`, the same JSON as ``navstudy rollout
--json``. A planner is built fresh per request; a policy is loaded from its training directory
(the participant's own policies only). Episodes are deterministic (the scenario fixes the human
and the planners and policies act without noise), so there is no seed.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Literal

from sqlalchemy.orm import Session

from server.errors import Invalid, NotFound
from server.models import Participant, Policy
from server.services.lookup import get_or_404
from server.settings import Settings
from sim.layout import LayoutError, get_layout
from sim.planners import PLANNERS, make_planner
from sim.planners.episode import run_episode

Controller = Literal[(*PLANNERS, "policy")]  # dwa, social_cost, or a trained policy


def _policy_controller(db: Session, settings: Settings, *, participant: Participant,
                       policy_id: int | None, layout: str):
    if policy_id is None:
        raise Invalid("policy_id: the policy controller needs the id of one of the "
                      "participant's policies")
    policy = get_or_404(db, Policy, policy_id, what="policy", participant_id=participant.id)
    if policy.layout != layout:
        raise Invalid(f"layout: policy {policy_id} was trained in layout {policy.layout!r}, "
                      f"not {layout!r}")
    from server.services.training import policy_files  # writes the DB's files to the data dir
    from trainer.artifacts import load_run  # torch only when a policy is asked for

    policy_files(settings, policy)
    try:
        controller, _ = load_run(settings.data_dir / policy.directory)
    except (FileNotFoundError, ValueError, RuntimeError):
        # the row exists but its files are gone or unreadable: nothing the client can fix
        raise NotFound(f"policy {policy_id} has no loadable exported policy") from None
    return controller


def episode(db: Session, settings: Settings, *, participant: Participant, controller: Controller,
            layout: str, scenario: int, policy_id: int | None = None,
            start: Sequence[float] | None = None, goal: Sequence[float] | None = None) -> dict:
    """One episode of ``controller`` in ``scenario`` of ``layout``, optionally from another
    start ``(x, y, yaw)`` or to another goal ``(x, y)``.

    Raises:
        Invalid: an unknown layout or scenario, a start or goal that is not free, a policy of
            another layout, or ``policy`` without ``policy_id``.
        NotFound: the policy is not one of this participant's.
    """
    try:
        lay = get_layout(layout)
    except LayoutError as err:
        raise Invalid(f"layout: {err}") from None
    if controller == "policy":
        ctrl = _policy_controller(db, settings, participant=participant, policy_id=policy_id,
                                  layout=layout)
    elif policy_id is not None:
        raise Invalid(f"policy_id: only the policy controller takes one, not {controller!r}")
    else:
        ctrl = make_planner(controller)
    try:
        return run_episode(ctrl, lay, scenario, start=start, goal=goal, name=controller)
    except ValueError as err:  # an unknown scenario, or a start or goal that is not free
        raise Invalid(str(err)) from None
