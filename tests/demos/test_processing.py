"""Demonstration processing: stroke -> spline -> (v, omega) -> 16 executions of transitions.

Rejections with their reasons, and what an accepted stroke turns into. The strokes are built
by hand in :mod:`tests.demos._strokes`; round trips and personas are in ``test_round_trip.py``.
"""

from __future__ import annotations

import numpy as np
import pytest

from demos.processing import MAX_POINTS, SPEED_MAX, SPEED_MIN, ProcessedDemo, process_stroke
from sim.config import NavConfig
from sim.layout import get_layout
from sim.robot import DT, OMEGA_MAX, ROBOT_RADIUS, V_MAX
from sim.sensing import obs_dim
from tests.demos._strokes import (
    N_EXEC,
    exec_bounds,
    gentle_curve,
    line,
    make_stroke,
    polyline_distance,
    reject,
    wrap,
)


# -- fixtures -------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def curve_demo() -> ProcessedDemo:
    return process_stroke(make_stroke("room", 2, gentle_curve()))


# -- rejections -----------------------------------------------------------------------------
@pytest.mark.parametrize("n", [0, 1])
def test_too_few_points(n):
    rej = reject(make_stroke("room", 0, line(0.6, 2.5, 1.6, 2.5)[:n]))
    assert rej.code == "too_few_points"
    assert "at least 2 points" in rej.reason
    assert str(rej) == rej.reason


def test_too_short():
    rej = reject(make_stroke("room", 0, line(0.6, 2.5, 0.9, 2.5)))  # 0.30 m
    assert rej.code == "too_short"
    assert "only 0.30 m long" in rej.reason and "at least 0.5 m" in rej.reason


@pytest.mark.parametrize("column", [0, 2], ids=["x", "speed"])
@pytest.mark.parametrize("bad", [np.nan, np.inf, -np.inf], ids=["nan", "inf", "-inf"])
def test_not_finite(column, bad):
    pts = line(0.6, 2.5, 1.8, 2.0)
    pts[10, column] = bad
    rej = reject(make_stroke("room", 0, pts))
    assert rej.code == "not_finite"
    assert "invalid numbers (NaN or infinity)" in rej.reason


def test_outside_layout():
    rej = reject(make_stroke("room", 0, line(0.6, 2.5, -0.5, 2.5)))
    assert rej.code == "outside_layout"
    assert "lies outside the room" in rej.reason


def test_points_far_off_any_floor_are_outside_the_layout():
    """Found by schemathesis (a 500): coordinates of 1e16-1e308 m, finite, made the spline fit
    raise. They are a rejection like any point off the floor, with every raw problem."""
    pts = np.array([[-3.3e16, 2.2e-311, -6.9e16], [-0.99999, 5.07e16, 1.4e-45],
                    [-1.7976931348623157e308, 4.3e-292, -4.6e16], [1.2e-38, 6.1e-05, 2.8e55],
                    [-1.6e16, -7.3e171, 1.2e-38], [1.2e-192, -3.0e-05, -1.3e266],
                    [-6.1e16, 1.4e-45, 1.8e16]])
    rej = reject(make_stroke("corridor", 2, pts))
    codes = [p.code for p in rej.problems]
    assert "outside_layout" in codes and "speed_out_of_range" in codes, codes
    # one point 2 km off the floor, the rest a good stroke: the same rejection
    pts = line(0.6, 2.5, 1.8, 2.0)
    pts[5, 1] = 2000.0
    rej = reject(make_stroke("room", 0, pts))
    assert [p.code for p in rej.problems][0] == "outside_layout"


@pytest.mark.parametrize("speed", [0.05, 0.30])
def test_speed_out_of_range(speed):
    pts = line(0.6, 2.5, 1.8, 2.0)
    pts[7, 2] = speed
    rej = reject(make_stroke("room", 0, pts))
    assert rej.code == "speed_out_of_range"
    assert f"Speed {speed:.2f} m/s at point 7" in rej.reason
    assert "outside the allowed 0.10-0.25 m/s" in rej.reason


def test_start_too_far():
    rej = reject(make_stroke("room", 0, line(1.0, 2.5, 2.0, 1.5)))  # 0.40 m east of the start
    assert rej.code == "start_too_far"
    assert "Start the path at the robot" in rej.reason and "0.40 m away" in rej.reason


def test_start_within_limit_is_accepted():
    demo = process_stroke(make_stroke("room", 0, line(0.6, 2.75, 1.8, 1.7)))  # 0.25 m off
    assert demo.summary.n_executions == N_EXEC


def test_collision_with_a_wall():
    # Corridor, human at the south wall: a bump that climbs to 0.1 m from the north wall.
    x = np.linspace(0.6, 5.0, 120)
    y = 1.1 + 1.0 * np.sin(np.pi * (x - 0.6) / 4.4) ** 2
    rej = reject(make_stroke("corridor", 0, np.column_stack([x, y, np.full_like(x, 0.2)])))
    assert rej.code == "collision"
    assert "run into a wall" in rej.reason
    assert f"{ROBOT_RADIUS:.2f} m (the robot's radius)" in rej.reason


def test_collision_with_the_table():
    # Room, human north of the path: straight at the table's centre.
    rej = reject(make_stroke("room", 2, line(0.6, 2.5, 3.9, 0.9)))
    assert rej.code == "collision"
    assert "run into the table" in rej.reason


def test_collision_with_the_human():
    # Room scenario 0: the human stands on the straight start-goal line.
    rej = reject(make_stroke("room", 0, line(0.6, 2.5, 4.4, 2.5)))
    assert rej.code == "collision"
    assert "touch the human" in rej.reason


def test_too_many_points():
    rej = reject(make_stroke("room", 0, line(0.6, 2.5, 1.8, 2.0, n=MAX_POINTS + 1)))
    assert rej.code == "too_many_points"
    assert f"{MAX_POINTS + 1} points" in rej.reason and f"at most {MAX_POINTS}" in rej.reason


def test_max_points_is_accepted():
    # 3 m in 20000 points: 0.15 mm apart (above the 0.1 mm repeated-point threshold)
    demo = process_stroke(make_stroke("room", 2, line(0.6, 2.5, 3.6, 2.0, n=MAX_POINTS)))
    assert demo.summary.n_executions == N_EXEC


@pytest.mark.filterwarnings("ignore:invalid value encountered:RuntimeWarning")
def test_densely_sampled_stroke_is_processed():
    pts = line(0.6, 2.5, 1.6, 2.0, n=20_000)  # 1.1 m, 0.056 mm apart
    demo = process_stroke(make_stroke("room", 2, pts))
    assert demo.summary.length_m > 0.8


def test_too_sharp():
    # A tight zig-zag: +-5 cm every 5 cm.
    i = np.arange(31)
    pts = np.column_stack([0.6 + 0.05 * i, 2.5 + 0.05 * (-1.0) ** i, np.full(31, 0.2)])
    rej = reject(make_stroke("room", 2, pts))
    assert rej.code == "too_sharp"
    assert "turns too sharply" in rej.reason and "1 rad/s" in rej.reason


def test_too_long():
    # The whole corridor at 0.10 m/s: 6.8 m in 68 s > 300 steps at 5 Hz.
    rej = reject(make_stroke("corridor", 0, line(0.6, 1.1, 7.4, 1.1, n=200, v=SPEED_MIN)))
    assert rej.code == "too_long"
    assert "takes 68 s" in rej.reason and "within 60 s" in rej.reason


@pytest.mark.parametrize("layout, scenario, text", [
    ("room", 7, "has scenarios 0..3; got 7"),
    ("garage", 0, "unknown layout 'garage'"),
])
def test_unknown_scenario(layout, scenario, text):
    rej = reject(make_stroke(layout, scenario, line(0.6, 2.5, 1.8, 2.0)))
    assert rej.code == "unknown_scenario"
    assert text in rej.reason


# -- an accepted stroke ---------------------------------------------------------------------
def test_accepted_transitions_shapes(curve_demo):
    t = curve_demo.transitions
    n = t.size
    d = obs_dim(get_layout("room"))
    assert d == 4 + 2 * get_layout("room").n_obstacles == 14
    assert curve_demo.summary.n_executions == N_EXEC == 16
    assert curve_demo.summary.n_transitions == n > 16
    assert t.obs.shape == t.next_obs.shape == (n, d)
    assert t.action.shape == (n, 2)
    assert t.reward.shape == t.terminated.shape == curve_demo.execution.shape == (n,)
    assert t.obs.dtype == t.next_obs.dtype == t.action.dtype == t.reward.dtype == np.float32
    assert t.terminated.dtype == bool
    for a in t:
        assert np.all(np.isfinite(a))


def test_corridor_observation_size():
    demo = process_stroke(make_stroke("corridor", 0, line(0.6, 1.1, 2.6, 1.3)))
    assert demo.transitions.obs.shape[1] == 4 + 2 * 4 == obs_dim(get_layout("corridor"))


def test_accepted_executions_are_blocks(curve_demo):
    ex = curve_demo.execution
    assert ex[0] == 0 and ex[-1] == N_EXEC - 1
    assert set(np.diff(ex).tolist()) == {0, 1}  # 0..15 in order, one block each
    np.testing.assert_array_equal(np.unique(ex), np.arange(N_EXEC))
    counts = np.bincount(ex)
    assert counts.min() >= 1 and counts.max() - counts.min() <= 1  # shifts <= one step


def test_accepted_rewards_and_termination(curve_demo):
    t = curve_demo.transitions
    _, last = exec_bounds(curve_demo)
    assert len(last) == N_EXEC
    np.testing.assert_array_equal(np.flatnonzero(t.reward), last)
    np.testing.assert_array_equal(t.reward[last], np.full(N_EXEC, 5.0, np.float32))
    np.testing.assert_array_equal(np.flatnonzero(t.terminated), last)
    assert np.all(t.reward[~t.terminated] == 0.0)


def test_next_obs_is_the_following_obs(curve_demo):
    t = curve_demo.transitions
    _, last = exec_bounds(curve_demo)
    inner = np.setdiff1d(np.arange(t.size - 1), last)
    np.testing.assert_array_equal(t.next_obs[inner], t.obs[inner + 1])


def test_accepted_actions_within_bounds(curve_demo):
    v, omega = curve_demo.transitions.action.T
    assert v.min() >= 0.0 and v.max() <= V_MAX + 1e-6
    assert np.abs(omega).max() <= OMEGA_MAX + 1e-6
    # and, for this stroke, near the drawn speeds (0.15 -> 0.22 m/s) and gentle turns
    assert 0.14 <= v.min() and v.max() <= 0.23
    assert np.all(omega <= 1e-3)  # it only bends to the right


def test_robot_starts_at_the_stroke_start_facing_along_it(curve_demo):
    pts = gentle_curve()
    start = curve_demo.path[0]
    assert np.hypot(*(start[:2] - pts[0, :2])) <= 0.01
    assert abs(wrap(start[2] - 0.0)) <= 0.05  # the parabola leaves due east
    # The first observation is the robot there: human (2.5, 3.4) at its left front.
    obs0 = curve_demo.transitions.obs[0]
    assert obs0[0] == pytest.approx(np.hypot(2.5 - 0.6, 3.4 - 2.5), abs=0.01)
    assert obs0[1] == pytest.approx(np.arctan2(0.9, 1.9), abs=0.05)


def test_goal_bearing_points_along_the_path(curve_demo):
    pts = gentle_curve()
    goal = curve_demo.goal
    # the goal is the end of the executed path, within one step of the drawn end
    assert np.hypot(*(goal - pts[-1, :2])) <= SPEED_MAX * DT + 1e-9
    assert np.hypot(*(goal - curve_demo.path[-1, :2])) <= NavConfig().goal_radius
    start = curve_demo.path[0]
    expected = wrap(np.arctan2(goal[1] - start[1], goal[0] - start[0]) - start[2])
    bearing = curve_demo.transitions.obs[0, 2]
    assert bearing == pytest.approx(expected, abs=1e-5)
    # the end lies 0.4 m south of 3 m ahead: about -0.13 rad, a little right of straight on
    assert -0.25 < bearing < 0.0


def test_executed_path_and_summary_consistent(curve_demo):
    demo, s = curve_demo, curve_demo.summary
    m0 = int(np.sum(demo.execution == 0))
    assert demo.path.shape == (m0 + 1, 3) and demo.speeds.shape == (m0,)
    np.testing.assert_allclose(demo.times, DT * np.arange(m0 + 1))
    assert s.duration_s == pytest.approx(m0 * DT)
    assert s.length_m == pytest.approx(np.hypot(*np.diff(demo.path[:, :2], axis=0).T).sum())
    assert s.mean_speed_mps == pytest.approx(s.length_m / s.duration_s)
    assert s.min_human_distance_m > ROBOT_RADIUS + NavConfig().human_radius
    assert demo.spline.shape == (len(demo.spline_speed), 2)
    assert np.all((demo.spline_speed >= SPEED_MIN) & (demo.spline_speed <= SPEED_MAX))
    assert set(s.to_dict()) == {"length_m", "duration_s", "mean_speed_mps",
                                "min_human_distance_m", "max_deviation_m", "n_executions",
                                "n_transitions"}


def robot_poses_from(obs: np.ndarray, human: tuple[float, float, float]) -> np.ndarray:
    """Robot poses ``(N, 3)`` read back from observations and the human's pose: the heading
    from the human's relative facing (entry 3), the position from the human's distance and
    bearing (entries 0 and 1)."""
    hx, hy, hyaw = human
    yaw = wrap(hyaw - obs[:, 3])
    to_human = yaw + obs[:, 1]
    return np.column_stack([hx - obs[:, 0] * np.cos(to_human),
                            hy - obs[:, 0] * np.sin(to_human), yaw])


def test_augmented_starts_shift_along_the_spline(curve_demo):
    """Execution j starts j/16 of the first step (drawn speed 0.15 m/s x 0.2 s = 3 cm) along
    the smoothed path, facing along it (seed paper: N_aug = 15 shifted executions)."""
    first, _ = exec_bounds(curve_demo)
    starts = robot_poses_from(curve_demo.transitions.obs[first].astype(np.float64),
                              get_layout("room").scenario(2).human)
    np.testing.assert_allclose(starts[0], curve_demo.path[0], atol=1e-5)
    along = np.hypot(*(starts[:, :2] - starts[0, :2]).T)
    np.testing.assert_allclose(along, np.arange(N_EXEC) * 0.15 * DT / N_EXEC, atol=1e-5)
    assert polyline_distance(starts[:, :2], curve_demo.spline).max() <= 1e-5
    # facing along the path: the parabola y = 2.5 - 0.4 ((x - 0.6) / 3)^2 has slope
    # -0.8 (x - 0.6) / 9 there
    slope = -0.8 * (starts[:, 0] - 0.6) / 9.0
    np.testing.assert_allclose(starts[:, 2], np.arctan(slope), atol=2e-3)
