"""Demo acceptance as the participant scene applies it: every problem of a stroke at once, each
with its code and spot, and the end-at-the-cone rule (``require_goal``)."""

from __future__ import annotations

import pickle

import numpy as np
import pytest

from demos.processing import GOAL_TOLERANCE, DemoRejected, process_stroke
from tests.demos._strokes import line, make_stroke


def _reject(stroke, **kw) -> DemoRejected:
    with pytest.raises(DemoRejected) as info:
        process_stroke(stroke, **kw)
    return info.value


def test_a_stroke_short_of_the_cone_is_rejected_only_when_the_goal_is_required() -> None:
    # Room scenario 2 (human north): 3 m east of the start, the goal (4.4, 2.5) 0.8 m further.
    stroke = make_stroke("room", 2, line(0.6, 2.5, 3.6, 2.5))
    assert process_stroke(stroke).summary.n_executions > 0  # stored/API strokes: goal moves
    rej = _reject(stroke, require_goal=True)
    assert rej.codes == ["end_far_from_goal"]
    assert "green cone" in rej.reason and "0.8 m short" in rej.reason
    assert rej.problems[0].where == pytest.approx((3.6, 2.5))


def test_a_stroke_ending_within_the_tolerance_is_accepted() -> None:
    end = 4.4 - GOAL_TOLERANCE + 0.05
    demo = process_stroke(make_stroke("room", 2, line(0.6, 2.5, end, 2.5)), require_goal=True)
    assert demo.summary.length_m > 3.0


def test_every_problem_is_reported_at_once_with_its_spot() -> None:
    # Corridor scenario 0: starts 0.4 m from the robot, runs through the person at (4.0, 0.4)
    # and stops 2.4 m short of the cone.
    pts = np.vstack([line(1.0, 1.1, 3.2, 0.6, n=40), line(3.25, 0.55, 5.0, 0.5, n=40)])
    rej = _reject(make_stroke("corridor", 0, pts), require_goal=True)
    assert rej.codes == ["start_too_far", "end_far_from_goal", "collision"]
    assert rej.code == "start_too_far"
    assert "touch the human" in rej.reason and "too close to the person" in rej.reason
    assert all(p.where is not None for p in rej.problems)
    hit = rej.problems[2].where
    assert np.hypot(hit[0] - 4.0, hit[1] - 0.4) < 0.6  # marked at the person
    copy = pickle.loads(pickle.dumps(rej))  # crosses the server's process pool intact
    assert copy.codes == rej.codes and copy.reason == rej.reason


def test_a_wall_and_a_sharp_corner_together() -> None:
    # A tight zig-zag into the room's south wall.
    i = np.arange(44)
    pts = np.column_stack([0.6 + 0.05 * i, 2.5 - 0.055 * i + 0.05 * (-1.0) ** i,
                           np.full(44, 0.2)])
    rej = _reject(make_stroke("room", 2, pts))
    assert rej.codes[0] == "too_sharp" and "collision" in rej.codes
    assert "A corner is too sharp for the robot" in rej.reason
