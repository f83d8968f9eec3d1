"""Issue 12, item 3: layouts where a side preference can show.

In at least two corridor pairs the person stands so that the free gap between their body and
each wall is at least the robot's diameter + 0.2 m, and a smooth stroke passing on either side
of them is accepted there. In the room, the robot's start and goal are not the same in every
pair, and it approaches the person from different sides.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from demos.processing import process_stroke
from sim.config import NavConfig
from sim.geometry import Boxes
from sim.layout import get_layout
from sim.robot import ROBOT_RADIUS
from tests.demos._strokes import make_stroke

NEEDED_GAP = 2 * ROBOT_RADIUS + 0.2  # m, the bar: robot diameter + 0.2 m


def _gaps(layout, human_xy) -> tuple[float, float]:
    """Free gap (m) between the person's body and the nearest wall north and south of them."""
    boxes, r = Boxes.from_layout(layout), NavConfig().human_radius
    x, y = human_xy
    out = []
    for direction in (+1.0, -1.0):  # walk north, then south, until a wall
        d = np.arange(0.0, 5.0, 0.001)
        pts = np.column_stack([np.full_like(d, x), y + direction * d])
        hit = np.flatnonzero(boxes.clearance(pts) <= 0.0)
        out.append(float(d[hit[0]]) - r)
    return out[0], out[1]


def _roomy_pairs():
    corridor = get_layout("corridor")
    return [s for s in corridor.scenarios if min(_gaps(corridor, s.human[:2])) >= NEEDED_GAP]


def test_two_corridor_pairs_leave_the_robot_room_on_both_sides_of_the_person():
    roomy = _roomy_pairs()
    assert [s.id for s in roomy] == [1, 2]
    for s in roomy:
        north, south = _gaps(get_layout("corridor"), s.human[:2])
        assert north == pytest.approx(0.85, abs=0.01) and south == pytest.approx(0.85, abs=0.01)


def _passing(y_side: float, n: int = 90) -> np.ndarray:
    """A smooth stroke along the corridor that bends to ``y_side`` at the person's x = 4.0."""
    x = np.linspace(0.6, 7.4, n)
    bump = np.exp(-(((x - 4.0) / 1.4) ** 2))
    bump = (bump - bump[0]) / (1.0 - bump[0])  # 0 at the start, 1 at the person
    y = 1.1 + (y_side - 1.1) * np.clip(bump, 0.0, 1.0)
    return np.column_stack([x, y, np.full(n, 0.2)])


@pytest.mark.parametrize("scenario", [1, 2])
@pytest.mark.parametrize("y_side", [1.85, 0.35], ids=["north", "south"])
def test_a_smooth_stroke_on_either_side_of_the_person_is_accepted(scenario, y_side):
    demo = process_stroke(make_stroke("corridor", scenario, _passing(y_side)))
    path = np.asarray(demo.path)[:, :2]
    at_person = path[np.argmin(np.abs(path[:, 0] - 4.0)), 1]
    assert (at_person > 1.1) == (y_side > 1.1)  # it really passed on that side
    assert demo.summary.min_human_distance_m >= 0.7


def test_room_pairs_approach_the_person_from_different_sides():
    room = get_layout("room")
    lines = {(s.robot_start[:2], s.goal) for s in room.scenarios}
    assert len(lines) >= 3  # pairs 0 and 2 share theirs; their people stand elsewhere
    bearings = []
    for s in room.scenarios:  # where the robot starts, seen from the person's facing
        hx, hy, hyaw = s.human
        rel = math.atan2(s.robot_start[1] - hy, s.robot_start[0] - hx) - hyaw
        bearings.append(round(math.degrees(math.atan2(math.sin(rel), math.cos(rel)))))
    # front, behind, their right, their front (the diagonal): at least three distinct sides
    sides = {("front" if abs(b) < 45 else "behind" if abs(b) > 135 else
              "left" if b > 0 else "right") for b in bearings}
    assert len(sides) >= 3, bearings


def test_every_invented_dimension_of_the_shipped_layouts_is_named_as_a_decision():
    for name in ("corridor", "room"):
        layout = get_layout(name)
        decisions = dict(layout.decisions)
        assert decisions and all(len(why) > 20 for why in decisions.values())
        assert "invented" in " ".join(decisions.values())
        assert layout.to_dict()["decisions"] == decisions
