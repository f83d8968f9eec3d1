"""Demonstration round trips: the executed path and speeds follow the drawing; personas.

The strokes are built by hand in :mod:`tests.demos._strokes` or drawn by the personas.
"""

from __future__ import annotations

import numpy as np
import pytest

from demos.personas import PERSONAS, persona_strokes
from demos.processing import (
    SMOOTHING,
    SPEED_MAX,
    SPEED_MIN,
    DemoRejected,
    ProcessedDemo,
    process_stroke,
)
from demos.stroke import Stroke
from sim.layout import get_layout
from sim.metrics import path_area
from tests.demos._strokes import (
    LAYOUTS,
    N_EXEC,
    drawn_speed_at,
    gentle_curve,
    make_stroke,
    polyline_distance,
    s_curve,
    wrap,
)


@pytest.fixture(scope="module")
def personas() -> dict[tuple[str, str], tuple[list[Stroke], list[ProcessedDemo]]]:
    """Every persona's seed-0 strokes of every layout, processed (cached for the module)."""
    out = {}
    for layout in LAYOUTS:
        for name in PERSONAS:
            strokes = persona_strokes(name, layout, seed=0)
            out[name, layout] = strokes, [process_stroke(s) for s in strokes]
    return out



# -- round trip -----------------------------------------------------------------------------
def assert_round_trip(stroke: Stroke, demo: ProcessedDemo) -> None:
    pts = stroke.array()
    assert demo.summary.max_deviation_m <= 0.02
    mid = 0.5 * (demo.path[1:, :2] + demo.path[:-1, :2])
    err = np.abs(demo.speeds - drawn_speed_at(pts, mid))
    assert err.max() <= 0.01, f"executed speed off the drawn one by {err.max():.4f} m/s"


@pytest.mark.parametrize("layout", LAYOUTS)
@pytest.mark.parametrize("name", PERSONAS)
def test_round_trip_persona_strokes(personas, name, layout):
    strokes, demos = personas[name, layout]
    for stroke, demo in zip(strokes, demos, strict=True):
        assert_round_trip(stroke, demo)


_SMOOTH_CASES = (("room", 1), ("room", 2), ("corridor", 0), ("corridor", 3))


def smooth_stroke(rng: np.random.Generator) -> Stroke:
    """A smooth curve from a scenario's robot start towards its goal: a few low-frequency
    sinusoids as lateral offset, a smooth speed profile in [0.10, 0.25], 60-400 points."""
    layout, sid = _SMOOTH_CASES[rng.integers(len(_SMOOTH_CASES))]
    sc = get_layout(layout).scenario(sid)
    start, goal = np.asarray(sc.robot_start[:2]), np.asarray(sc.goal)
    length = float(np.hypot(*(goal - start)))
    u = (goal - start) / length
    n = np.array([-u[1], u[0]])
    t = np.linspace(0.0, length * rng.uniform(0.3, 1.0), int(rng.integers(60, 400)))
    tt = t / t[-1]
    lat = np.zeros_like(t)
    for _ in range(int(rng.integers(1, 4))):
        lat += rng.uniform(-0.25, 0.25) * np.sin(np.pi * rng.uniform(0.3, 1.5) * tt
                                                 + rng.uniform(0.0, np.pi))
    lat -= lat[0]
    xy = start + t[:, None] * u + lat[:, None] * n
    speed = 0.175 + 0.075 * np.sin(2 * np.pi * rng.uniform(0.2, 1.2) * tt
                                   + rng.uniform(0, 2 * np.pi))
    speed = np.clip(speed, SPEED_MIN, SPEED_MAX)
    return make_stroke(layout, sid, np.column_stack([xy, speed]))


@pytest.mark.parametrize("seed", range(20))
def test_round_trip_smooth_strokes(seed):
    rng = np.random.default_rng([seed, 2024])
    for _ in range(20):  # redraw the strokes that hit something or turn too sharply
        stroke = smooth_stroke(rng)
        try:
            demo = process_stroke(stroke)
        except DemoRejected as rej:
            assert rej.code in ("collision", "too_sharp"), rej.reason
            continue
        assert_round_trip(stroke, demo)
        return
    pytest.fail("no accepted smooth stroke in 20 draws")


def executed_vs_drawn(stroke: Stroke, demo: ProcessedDemo) -> float:
    """Largest distance of an executed pose (execution 0's path) from the drawn polyline."""
    return float(polyline_distance(demo.path[:, :2], stroke.array()[:, :2]).max())


def test_a_noise_free_drawing_is_followed_within_2cm():
    stroke = make_stroke("room", 2, s_curve())
    # measured: 1.4 cm, where the +-0.3 m S bends most
    assert executed_vs_drawn(stroke, process_stroke(stroke)) <= 0.02


@pytest.mark.parametrize("layout", LAYOUTS)
@pytest.mark.parametrize("name", PERSONAS)
def test_a_hand_drawn_stroke_is_followed_within_4cm(personas, name, layout):
    """A persona's drawing carries ~1 cm of hand wobble plus noise, which the smoothing spline
    removes by design; the executed path stays within 4 cm of the raw points.

    Measured worst per persona and layout over seeds 0-2: 2.5-3.7 cm (front-curve/room 3.7).
    """
    worst = max(executed_vs_drawn(s, d) for s, d in zip(*personas[name, layout], strict=True))
    assert worst <= 0.04, f"executed path {worst * 100:.1f} cm from the drawn stroke"


def test_s_curve_starts_at_the_drawn_start():
    pts = s_curve()
    demo = process_stroke(make_stroke("room", 2, pts))
    drawn_heading = np.arctan2(pts[1, 1] - pts[0, 1], pts[1, 0] - pts[0, 0])
    assert np.hypot(*(demo.path[0, :2] - pts[0, :2])) <= SMOOTHING
    assert abs(wrap(demo.path[0, 2] - drawn_heading)) <= 0.15


# -- personas -------------------------------------------------------------------------------
def _means(demos: list[ProcessedDemo]) -> tuple[float, float, float]:
    return (float(np.mean([d.summary.min_human_distance_m for d in demos])),
            float(np.mean([path_area(d.path) for d in demos])),
            float(np.mean([d.summary.mean_speed_mps for d in demos])))


# where the layout leaves room for a distance to show: in the corridor, the pairs with the
# human against a wall (in the middle pairs both pass as wide as the walls allow, ~0.77 m)
_ROOMY = {"corridor": (0, 3), "room": (0, 1, 2, 3)}


def _of(persona, scenarios):
    strokes, demos = persona
    return [d for s, d in zip(strokes, demos, strict=True) if s.scenario in scenarios]


@pytest.mark.parametrize("layout", LAYOUTS)
def test_personas_differ_measurably(personas, layout):
    fc_dist, fc_area, fc_speed = _means(_of(personas["front-curve", layout], _ROOMY[layout]))
    wf_dist, wf_area, wf_speed = _means(_of(personas["wall-follow", layout], _ROOMY[layout]))
    # seed 0: corridor 0.99 vs 1.47 m, room 0.97 vs 1.67 m
    assert 0.85 <= fc_dist <= 1.15
    assert wf_dist >= 1.4
    assert wf_dist - fc_dist >= 0.3
    # seed 0: corridor 0.69 vs 4.30 m^2, room 0.94 vs 3.91 m^2
    assert wf_area >= 2.0 * fc_area and wf_area - fc_area >= 1.0
    # seed 0: corridor 0.16 vs 0.24 m/s, room 0.14 vs 0.23 m/s
    assert wf_speed >= fc_speed + 0.03


def test_personas_pass_a_person_in_the_corridor_middle_on_their_own_sides(personas):
    """Corridor pair 2 (middle, facing across, i.e. north): front-curve passes in front of the
    person (north), wall-follow behind them (south); each on its side in every stroke."""
    human_x, human_y = get_layout("corridor").scenario(2).human[:2]
    for name, north in (("front-curve", True), ("wall-follow", False)):
        demos = _of(personas[name, "corridor"], (2,))
        assert len(demos) >= 3
        for demo in demos:
            path = np.asarray(demo.path)[:, :2]
            at_human = path[np.argmin(np.abs(path[:, 0] - human_x)), 1]
            assert (at_human > human_y + 0.5) if north else (at_human < human_y - 0.5), name


@pytest.mark.parametrize("layout", LAYOUTS)
@pytest.mark.parametrize("name", PERSONAS)
def test_persona_stroke_counts(personas, name, layout):
    strokes, demos = personas[name, layout]
    counts = np.bincount([s.scenario for s in strokes], minlength=4)
    assert len(counts) == len(get_layout(layout).scenarios) == 4
    assert np.all((counts >= 3) & (counts <= 5)), counts
    for s in strokes:
        assert s.layout == layout
        pts = s.array()
        assert np.all((pts[:, 2] >= SPEED_MIN) & (pts[:, 2] <= SPEED_MAX))
    # every stroke was accepted (the fixture processed them all)
    assert len(demos) == len(strokes)
    assert all(d.summary.n_executions == N_EXEC for d in demos)


def test_personas_are_seeded(personas):
    strokes, _ = personas["front-curve", "room"]
    again = persona_strokes("front-curve", "room", seed=0, scenarios=[0])
    first = [s for s in strokes if s.scenario == 0]
    assert [s.points for s in again] == [s.points for s in first]
    other = persona_strokes("front-curve", "room", seed=1, scenarios=[0])
    assert other[0].points != first[0].points


def test_unknown_persona():
    with pytest.raises(ValueError, match="unknown persona 'zigzag'; available: front-curve"):
        persona_strokes("zigzag", "room")


# -- determinism and backends ---------------------------------------------------------------
def test_processing_is_deterministic():
    stroke = make_stroke("room", 2, gentle_curve())
    a, b = process_stroke(stroke), process_stroke(stroke)
    for x, y in zip(a.transitions, b.transitions, strict=True):
        np.testing.assert_array_equal(x, y)
    np.testing.assert_array_equal(a.execution, b.execution)
    np.testing.assert_array_equal(a.path, b.path)
    assert a.summary == b.summary


def test_bullet_backend_matches_numpy(personas):
    stroke = personas["front-curve", "room"][0][0]
    fast = personas["front-curve", "room"][1][0]
    ref = process_stroke(stroke, backend="bullet")
    np.testing.assert_array_equal(fast.execution, ref.execution)
    for x, y in zip(fast.transitions, ref.transitions, strict=True):
        assert x.shape == y.shape
        np.testing.assert_allclose(x, y, atol=1e-4)
