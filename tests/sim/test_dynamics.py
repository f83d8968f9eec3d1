"""Acceleration limits: off by default (exact kinematics), the same for every controller when on."""

from __future__ import annotations

import numpy as np
import pytest

from sim.config import NavConfig
from sim.layout import get_layout
from sim.placement import scenario_placement
from sim.planners import make_planner
from sim.robot import DT
from sim.rollout import rollout
from sim.world import NavWorld


def drive(config: NavConfig, commands: list[tuple[float, float]]) -> np.ndarray:
    world = NavWorld("room", 1, config=config)
    world.place(np.arange(1), scenario_placement(world.layout, [0]))
    applied = []
    for v, w in commands:
        world.step(np.array([[v, w]]))
        applied.append(world.velocity[0].copy())
    return np.array(applied)


def test_off_by_default_the_command_is_applied_at_once() -> None:
    applied = drive(NavConfig(), [(0.25, 0.0), (0.0, 1.0), (0.1, -1.0)])
    np.testing.assert_array_equal(applied, [[0.25, 0.0], [0.0, 1.0], [0.1, -1.0]])


def test_a_linear_limit_ramps_from_rest() -> None:
    # 0.25 m/s^2 at 5 Hz: 0.05 m/s per step, so 0.25 m/s after 5 steps
    applied = drive(NavConfig(max_linear_accel=0.25), [(0.25, 0.5)] * 6 + [(0.0, 0.0)] * 2)
    np.testing.assert_allclose(applied[:6, 0], [0.05, 0.10, 0.15, 0.20, 0.25, 0.25])
    np.testing.assert_allclose(applied[6:, 0], [0.20, 0.15])  # braking is limited too
    np.testing.assert_allclose(applied[:6, 1], 0.5)  # omega has no limit of its own here
    np.testing.assert_allclose(applied[6:, 1], 0.0)


def test_an_angular_limit_and_the_bounds_still_hold() -> None:
    applied = drive(NavConfig(max_angular_accel=2.0), [(0.5, 1.0)] * 3 + [(0.1, -1.0)])
    np.testing.assert_allclose(applied[:, 0], [0.25, 0.25, 0.25, 0.1])  # v clipped to 0.25
    np.testing.assert_allclose(applied[:, 1], [0.4, 0.8, 1.0, 0.6])


@pytest.mark.parametrize("planner", ["dwa", "social_cost"])
def test_every_controller_is_limited_alike(planner: str) -> None:
    lay = get_layout("room")
    limit = NavConfig(max_linear_accel=0.1, max_angular_accel=0.5)
    res = rollout(lay, make_planner(planner, limit), scenario_placement(lay, [0]), config=limit)
    acts = np.vstack([[0.0, 0.0], res.actions[0]])
    dv = np.abs(np.diff(acts, axis=0))
    assert dv[:, 0].max() <= 0.1 * DT + 1e-12
    assert dv[:, 1].max() <= 0.5 * DT + 1e-12
    free = rollout(lay, make_planner(planner), scenario_placement(lay, [0]))
    assert np.abs(np.diff(np.vstack([[0.0, 0.0], free.actions[0]]), axis=0))[:, 0].max() > 0.1 * DT


@pytest.mark.parametrize("bad", [0.0, -1.0, float("nan"), float("inf")])
def test_a_bad_limit_is_refused(bad: float) -> None:
    with pytest.raises(ValueError, match="max_linear_accel must be a positive finite number"):
        NavConfig(max_linear_accel=bad)
