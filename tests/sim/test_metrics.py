"""Tests for sim.metrics with hand-computed expected values."""

import math

import numpy as np
import pytest

from sim.metrics import (
    OUTCOMES,
    frechet_distance,
    min_human_distance,
    outcome_counts,
    path_area,
    path_length,
    path_length_ratio,
    trajectory_metrics,
)


def reference_frechet(p: np.ndarray, q: np.ndarray) -> float:
    """Plain O(N*M) Python dynamic programme (Eiter & Mannila) used as an oracle."""
    n, m = len(p), len(q)
    ca = [[0.0] * m for _ in range(n)]
    for i in range(n):
        for j in range(m):
            d = math.dist(p[i], q[j])
            if i == 0 and j == 0:
                ca[i][j] = d
            elif i == 0:
                ca[i][j] = max(ca[0][j - 1], d)
            elif j == 0:
                ca[i][j] = max(ca[i - 1][0], d)
            else:
                ca[i][j] = max(min(ca[i - 1][j], ca[i][j - 1], ca[i - 1][j - 1]), d)
    return ca[n - 1][m - 1]


# ----------------------------------------------------------------------------- path_length


def test_path_length_345() -> None:
    # (0,0) -> (3,0) -> (3,4): 3 + 4 = 7; and the hypotenuse alone is 5.
    assert path_length([(0, 0), (3, 0), (3, 4)]) == pytest.approx(7.0)
    assert path_length([(0, 0), (3, 4)]) == pytest.approx(5.0)


def test_path_length_short_paths_are_zero() -> None:
    assert path_length([(1.0, 2.0)]) == 0.0
    assert path_length(np.empty((0, 2))) == 0.0


def test_path_length_ignores_extra_columns() -> None:
    # Third column (e.g. heading) must not contribute.
    assert path_length([(0, 0, 0.0), (3, 4, 10.0)]) == pytest.approx(5.0)


# ----------------------------------------------------------------------- path_length_ratio


def test_path_length_ratio_detour() -> None:
    # (0,0) -> (0,1) -> (3,1) -> (3,0): length 1 + 3 + 1 = 5, straight 3.
    path = [(0, 0), (0, 1), (3, 1), (3, 0)]
    assert path_length_ratio(path) == pytest.approx(5.0 / 3.0)


def test_path_length_ratio_straight_is_one() -> None:
    assert path_length_ratio([(0, 0), (1, 1), (2, 2)]) == pytest.approx(1.0)


def test_path_length_ratio_explicit_start_goal() -> None:
    # Path length 5, explicit straight distance 10.
    assert path_length_ratio([(0, 0), (3, 4)], start=(0, 0), goal=(10, 0)) == pytest.approx(0.5)


def test_path_length_ratio_zero_straight_distance() -> None:
    with pytest.raises(ValueError, match="straight start-goal distance"):
        path_length_ratio([(0, 0), (1, 1), (0, 0)])


# ---------------------------------------------------------------------- min_human_distance


def test_min_human_distance_segment_midpoint() -> None:
    # Vertices are sqrt(2) away, but the segment passes 1.0 from the human.
    assert min_human_distance([(0, 0), (2, 0)], (1, 1)) == pytest.approx(1.0)


def test_min_human_distance_beyond_segment_end() -> None:
    # Projection falls past the end: nearest point is the vertex (2,0); distance 5 (3-4-5).
    assert min_human_distance([(0, 0), (2, 0)], (5, 4)) == pytest.approx(5.0)


def test_min_human_distance_single_point_and_repeated_points() -> None:
    assert min_human_distance([(0, 0)], (3, 4)) == pytest.approx(5.0)
    assert min_human_distance([(0, 0), (0, 0), (0, 2)], (1, 1)) == pytest.approx(1.0)


def test_min_human_distance_on_path_is_zero() -> None:
    assert min_human_distance([(0, 0), (2, 2)], (1, 1)) == pytest.approx(0.0, abs=1e-12)


# ------------------------------------------------------------------------------- path_area


def test_path_area_triangle() -> None:
    assert path_area([(0, 0), (1, 1), (2, 0)]) == pytest.approx(1.0)


def test_path_area_s_shape_does_not_cancel() -> None:
    # Two triangles of area 1 on opposite sides of the line y = 0.
    assert path_area([(0, 0), (1, 1), (2, 0), (3, -1), (4, 0)]) == pytest.approx(2.0)


def test_path_area_s_shape_crossing_between_vertices() -> None:
    # (0,0) -> (1,1) -> (3,-1) -> (4,0): crosses y = 0 at x = 2 (interpolated).
    # Two triangles with base 2 and height 1: 1 + 1 = 2.
    assert path_area([(0, 0), (1, 1), (3, -1), (4, 0)]) == pytest.approx(2.0)


def test_path_area_rectangle_detour() -> None:
    path = [(0, 0), (0, 1), (3, 1), (3, 0)]
    assert path_area(path, goal=(3, 0)) == pytest.approx(3.0)


def test_path_area_other_side_same_positive_area() -> None:
    assert path_area([(0, 0), (0, -1), (3, -1), (3, 0)]) == pytest.approx(3.0)
    assert path_area([(0, 0), (1, -1), (2, 0)]) == pytest.approx(1.0)


def test_path_area_straight_path_is_zero() -> None:
    assert path_area([(0, 0), (1, 1), (2, 2), (5, 5)]) == pytest.approx(0.0, abs=1e-12)


def test_path_area_rotation_invariant() -> None:
    # Rectangle detour rotated by 30 degrees and shifted: area is still 3.
    theta = math.radians(30.0)
    rot = np.array([[math.cos(theta), -math.sin(theta)], [math.sin(theta), math.cos(theta)]])
    path = np.array([(0, 0), (0, 1), (3, 1), (3, 0)], dtype=float) @ rot.T + (2.0, -5.0)
    assert path_area(path) == pytest.approx(3.0)


def test_path_area_explicit_line_off_path_endpoints() -> None:
    # Reference line y = 0 from (0,0) to (2,0); path runs at y = 1 from x = 0 to x = 2.
    # Closed onto the line by perpendicular feet: a 2 x 1 rectangle.
    assert path_area([(0, 1), (2, 1)], start=(0, 0), goal=(2, 0)) == pytest.approx(2.0)


def test_path_area_zero_straight_distance() -> None:
    with pytest.raises(ValueError, match="straight start-goal distance"):
        path_area([(0, 0), (1, 1), (0, 0)])


# ------------------------------------------------------------------------ frechet_distance


def test_frechet_identical_is_zero() -> None:
    p = [(0, 0), (1, 2), (3, 1), (4, 4)]
    assert frechet_distance(p, p) == 0.0


def test_frechet_parallel_lines() -> None:
    p = [(x, 0.0) for x in range(6)]
    q = [(x, 1.0) for x in range(6)]
    assert frechet_distance(p, q) == pytest.approx(1.0)


def test_frechet_asymmetric_hand_case() -> None:
    # p = (0,0),(1,0),(2,0); q = (0,1),(2,1). The middle point (1,0) must be coupled with
    # (0,1) or (2,1), both sqrt(2) away; endpoints couple at distance 1. Result: sqrt(2).
    p = [(0, 0), (1, 0), (2, 0)]
    q = [(0, 1), (2, 1)]
    assert frechet_distance(p, q) == pytest.approx(math.sqrt(2.0))
    assert frechet_distance(q, p) == pytest.approx(math.sqrt(2.0))


def test_frechet_single_points() -> None:
    assert frechet_distance([(0, 0)], [(3, 4)]) == pytest.approx(5.0)
    # One point against a line: the farthest point of the line dominates.
    assert frechet_distance([(0, 0)], [(0, 1), (0, 3)]) == pytest.approx(3.0)


@pytest.mark.parametrize(
    ("n", "m"),
    [(1, 7), (7, 1), (2, 2), (5, 9), (13, 4), (20, 20), (31, 17), (40, 57)],
)
def test_frechet_matches_reference(n: int, m: int) -> None:
    rng = np.random.default_rng(1000 * n + m)
    for _ in range(3):
        p = np.cumsum(rng.normal(size=(n, 2)), axis=0)
        q = np.cumsum(rng.normal(size=(m, 2)), axis=0)
        expected = reference_frechet(p, q)
        assert frechet_distance(p, q) == pytest.approx(expected, rel=1e-12, abs=1e-12)
        assert frechet_distance(q, p) == pytest.approx(expected, rel=1e-12, abs=1e-12)


def test_frechet_large_input_runs() -> None:
    rng = np.random.default_rng(0)
    p = np.cumsum(rng.normal(size=(300, 2)), axis=0)
    q = p + rng.normal(scale=0.01, size=(300, 2))
    d = frechet_distance(p, q)
    assert 0.0 < d < 0.1


def test_frechet_empty_raises() -> None:
    with pytest.raises(ValueError, match="at least 1 point"):
        frechet_distance(np.empty((0, 2)), [(0, 0)])
    with pytest.raises(ValueError, match="at least 1 point"):
        frechet_distance([(0, 0)], np.empty((0, 2)))


# -------------------------------------------------------------------------- outcome_counts


def test_outcome_counts_rates() -> None:
    result = outcome_counts(["success", "success", "collision", "timeout", "success"])
    assert result == {
        "success_rate": pytest.approx(0.6),
        "collision_rate": pytest.approx(0.2),
        "timeout_rate": pytest.approx(0.2),
        "n": 5.0,
    }


def test_outcome_counts_missing_outcome_is_zero_rate() -> None:
    result = outcome_counts(iter(["timeout", "timeout"]))
    assert result["success_rate"] == 0.0
    assert result["collision_rate"] == 0.0
    assert result["timeout_rate"] == 1.0
    assert result["n"] == 2.0


def test_outcomes_constant() -> None:
    assert OUTCOMES == ("success", "collision", "timeout")


def test_outcome_counts_unknown_raises() -> None:
    with pytest.raises(ValueError, match="unknown outcome"):
        outcome_counts(["success", "crash"])


def test_outcome_counts_empty_raises() -> None:
    with pytest.raises(ValueError, match="empty"):
        outcome_counts([])


def test_outcome_counts_single_string_raises() -> None:
    with pytest.raises(TypeError):
        outcome_counts("success")


# ---------------------------------------------------------------------- trajectory_metrics


def test_trajectory_metrics_bundle() -> None:
    path = [(0, 0), (0, 1), (3, 1), (3, 0)]
    result = trajectory_metrics(path, human_xy=(1.5, 2.0))
    assert set(result) == {"path_length", "path_length_ratio", "min_human_distance", "path_area"}
    assert result["path_length"] == pytest.approx(5.0)
    assert result["path_length_ratio"] == pytest.approx(5.0 / 3.0)
    assert result["min_human_distance"] == pytest.approx(1.0)
    assert result["path_area"] == pytest.approx(3.0)


# ------------------------------------------------------------------------- validation


@pytest.mark.parametrize(
    "func",
    [
        path_length,
        path_length_ratio,
        path_area,
        lambda p: min_human_distance(p, (0, 0)),
        lambda p: frechet_distance(p, [(0, 0), (1, 1)]),
        lambda p: trajectory_metrics(p, (0, 0)),
    ],
)
@pytest.mark.parametrize("bad", [[0.0, 1.0, 2.0], [[0.0], [1.0]], np.zeros((2, 2, 2))])
def test_bad_path_shape_raises(func, bad) -> None:
    with pytest.raises(ValueError, match=r"(path|p) must be an \(N, 2\) array, got shape"):
        func(bad)


@pytest.mark.parametrize("bad_value", [np.nan, np.inf, -np.inf])
def test_non_finite_path_raises(bad_value: float) -> None:
    path = [(0.0, 0.0), (1.0, bad_value), (2.0, 0.0)]
    for func in (path_length, path_length_ratio, path_area):
        with pytest.raises(ValueError, match="NaN or infinite"):
            func(path)
    with pytest.raises(ValueError, match="NaN or infinite"):
        min_human_distance(path, (0, 0))
    with pytest.raises(ValueError, match="NaN or infinite"):
        frechet_distance(path, [(0, 0)])
    with pytest.raises(ValueError, match="NaN or infinite"):
        frechet_distance([(0, 0)], path)


def test_non_finite_points_raise() -> None:
    path = [(0, 0), (2, 0)]
    with pytest.raises(ValueError, match="human_xy contains NaN"):
        min_human_distance(path, (np.nan, 0.0))
    with pytest.raises(ValueError, match="start contains NaN"):
        path_area(path, start=(np.inf, 0.0))
    with pytest.raises(ValueError, match="goal contains NaN"):
        path_length_ratio(path, goal=(0.0, np.nan))


def test_bad_point_shape_raises() -> None:
    with pytest.raises(ValueError, match=r"human_xy must be a point of shape \(2,\)"):
        min_human_distance([(0, 0), (1, 0)], (1.0,))
    with pytest.raises(ValueError, match=r"goal must be a point of shape \(2,\)"):
        path_area([(0, 0), (1, 0)], goal=[[1.0, 0.0]])


def test_empty_path_raises_where_points_needed() -> None:
    with pytest.raises(ValueError, match="at least 1 point"):
        min_human_distance(np.empty((0, 2)), (0, 0))
    with pytest.raises(ValueError, match="at least 1 point"):
        path_area(np.empty((0, 2)))
