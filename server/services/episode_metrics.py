"""The navigation metrics the paired tests compare: the evaluation episodes' and the
demonstrations' (the paper's Fig. 4 e-g and its "demos vs Ours").

One row per trajectory, with ``participant``, ``condition`` (``own_policy``, ``social_cost``,
``dwa``, or ``demos`` for a kept demonstration's executed path), ``layout``, ``scenario`` and:

- ``path_length_ratio``, ``min_human_distance``, ``path_area``: :mod:`sim.metrics`, measured
  against the straight line from the path's start to its end (the baselines' convention);
- ``frechet_to_demos``: the mean discrete Fréchet distance to the participant's kept
  demonstrations of the same layout and scenario (for a demonstration: to the *other* ones;
  None where there are none), m.

The episodes' three metrics are the ones stored with each episode when it was computed; only
the Fréchet distance is measured here, from the stored trajectories.
"""

from __future__ import annotations

from collections import defaultdict
from typing import Any

import numpy as np
from sqlalchemy import select
from sqlalchemy.orm import Session

from server.models import Demonstration, Participant
from server.models.evaluation import Evaluation, EvaluationEpisode
from server.services.demos import unpack_demo
from sim.layout import get_layout
from sim.metrics import frechet_distance, min_human_distance, path_area, path_length_ratio

DEMOS = "demos"  # the pseudo-condition of the demonstrations
METRICS = ("path_length_ratio", "min_human_distance", "path_area", "frechet_to_demos")


def _frechet(path: np.ndarray, refs: list[np.ndarray]) -> float | None:
    if not refs:
        return None
    return float(np.mean([frechet_distance(path[:, :2], r[:, :2]) for r in refs]))


def _demo_paths(db: Session, study_id: int) -> dict[tuple[str, str, int], list[np.ndarray]]:
    """Executed paths of every kept demonstration, by (participant code, layout, scenario).

    A demonstration stored before executed paths were kept (blob version 1) is left out.
    """
    q = (select(Demonstration, Participant.code)
         .join(Participant, Participant.id == Demonstration.participant_id)
         .where(Participant.study_id == study_id, Participant.withdrawn_at.is_(None),
                Demonstration.kept.is_(True))
         .order_by(Demonstration.id))
    out: dict[tuple[str, str, int], list[np.ndarray]] = defaultdict(list)
    for demo, code in db.execute(q):
        path = unpack_demo(demo.transitions).path
        if path is not None:
            out[(code, demo.layout, demo.scenario)].append(np.asarray(path, np.float64))
    return out


def metric_rows(db: Session, *, study_id: int) -> list[dict[str, Any]]:
    """The rows described above, for a study's non-withdrawn participants."""
    demos = _demo_paths(db, study_id)
    q = (select(EvaluationEpisode, Participant.code)
         .join(Evaluation, Evaluation.id == EvaluationEpisode.evaluation_id)
         .join(Participant, Participant.id == Evaluation.participant_id)
         .where(Participant.study_id == study_id, Participant.withdrawn_at.is_(None))
         .order_by(Participant.id, EvaluationEpisode.id))
    rows = []
    with_episodes = set()
    for ep, code in db.execute(q):
        with_episodes.add(code)
        path = np.asarray(ep.trajectory, np.float64)[:, 1:3]  # [t, x, y, yaw, v, omega]
        rows.append({"participant": code, "condition": ep.condition, "layout": ep.layout,
                     "scenario": ep.scenario,
                     **{m: float(ep.metrics[m]) for m in METRICS[:3]},
                     "frechet_to_demos": _frechet(path, demos.get((code, ep.layout,
                                                                   ep.scenario), []))})
    for (code, layout, scenario), paths in demos.items():
        if code not in with_episodes:
            continue  # demos are compared with Ours: only participants who were evaluated
        human = np.asarray(get_layout(layout).scenario(scenario).human[:2])
        for i, path in enumerate(paths):
            xy = path[:, :2]
            rows.append({"participant": code, "condition": DEMOS, "layout": layout,
                         "scenario": scenario, "path_length_ratio": path_length_ratio(xy),
                         "min_human_distance": min_human_distance(xy, human),
                         "path_area": path_area(xy),
                         "frechet_to_demos": _frechet(path, paths[:i] + paths[i + 1:])})
    return rows


__all__ = ["DEMOS", "METRICS", "metric_rows"]
