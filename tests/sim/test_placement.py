"""Tests for sim.placement: every sampled placement is valid, seeded and spread as intended."""

import math

import numpy as np
import pytest

from sim.config import NavConfig
from sim.geometry import disc_disc_distance, wrap_angle
from sim.layout import get_layout
from sim.placement import Placement, Placer, scenario_placement

LAYOUTS = ["corridor", "room"]
N = 500


def placer(name: str, **changes) -> Placer:
    return Placer(get_layout(name), NavConfig(**changes))


def check_shapes(pl: Placement, n: int) -> None:
    assert isinstance(pl, Placement)
    assert pl.robot.shape == (n, 3)
    assert pl.human.shape == (n, 3)
    assert pl.goal.shape == (n, 2)
    for a in pl:
        assert np.all(np.isfinite(a))


def matches_exact_scenario(pl: Placement, exact: Placement) -> np.ndarray:
    """``(n,)``: the row equals one of the exact scenario placements in every number."""
    eq = np.ones((len(pl.robot), len(exact.robot)), dtype=bool)
    for a, e in zip(pl, exact, strict=True):
        eq &= np.all(a[:, None, :] == e[None, :, :], axis=-1)
    return eq.any(axis=1)


def near_scenario(pl: Placement, exact: Placement, cfg: NavConfig, k: float) -> np.ndarray:
    """``(n,)``: robot, human and goal all within ``k`` sigma of the same scenario's poses."""
    sp, sy = cfg.scenario_pos_noise, cfg.scenario_yaw_noise
    ok = np.ones((len(pl.robot), len(exact.robot)), dtype=bool)
    for a, e in ((pl.robot, exact.robot), (pl.human, exact.human)):
        ok &= np.all(np.abs(a[:, None, :2] - e[None, :, :2]) <= k * sp, axis=-1)
        ok &= np.abs(wrap_angle(a[:, None, 2] - e[None, :, 2])) <= k * sy
    ok &= np.all(np.abs(pl.goal[:, None, :] - exact.goal[None, :, :]) <= k * sp, axis=-1)
    return ok.any(axis=1)


def all_scenarios(name: str) -> Placement:
    return scenario_placement(get_layout(name), range(len(get_layout(name).scenarios)))


@pytest.mark.parametrize("name", LAYOUTS)
def test_scenarios_themselves_are_valid(name):
    assert placer(name).valid(all_scenarios(name)).all()


@pytest.mark.parametrize("name", LAYOUTS)
def test_random_is_valid(name):
    p = placer(name)
    pl = p.random(np.random.default_rng(0), N)
    check_shapes(pl, N)
    assert p.valid(pl).all()
    for a in (pl.robot, pl.human):
        assert np.all((a[:, 2] >= -math.pi) & (a[:, 2] <= math.pi))


@pytest.mark.parametrize("name", LAYOUTS)
def test_around_scenarios_valid_or_exact(name):
    p = placer(name)
    pl = p.around_scenarios(np.random.default_rng(1), N)
    check_shapes(pl, N)
    exact = matches_exact_scenario(pl, all_scenarios(name))
    assert np.all(p.valid(pl) | exact)
    assert not exact.all()  # the jitter is used where it is valid
    assert near_scenario(pl, all_scenarios(name), p.config, k=6.0).all()


@pytest.mark.parametrize("name", LAYOUTS)
def test_training_is_valid(name):
    p = placer(name)
    pl = p.training(np.random.default_rng(2), N)
    check_shapes(pl, N)
    assert p.valid(pl).all()


@pytest.mark.parametrize("name", LAYOUTS)
def test_training_p_env_zero_stays_near_scenarios(name):
    p = placer(name, p_env=0.0)
    pl = p.training(np.random.default_rng(3), N)
    check_shapes(pl, N)
    assert p.valid(pl).all()
    assert near_scenario(pl, all_scenarios(name), p.config, k=6.0).all()


@pytest.mark.parametrize("name", LAYOUTS)
def test_training_p_env_one_covers_layout(name):
    p = placer(name, p_env=1.0)
    cfg = p.config
    pl = p.training(np.random.default_rng(4), N)
    check_shapes(pl, N)
    assert p.valid(pl).all()
    x0, y0, x1, y1 = p.layout.bounds
    margin = cfg.human_radius + cfg.spawn_margin
    for axis, (lo, hi) in enumerate(((x0 + margin, x1 - margin), (y0 + margin, y1 - margin))):
        coord = pl.human[:, axis]
        span = hi - lo
        # uniform on the free interval has std span/sqrt(12); obstacles remove only a little
        assert coord.std() > 0.7 * span / math.sqrt(12)
        assert coord.min() < lo + 0.2 * span
        assert coord.max() > hi - 0.2 * span
    # most episodes are far from every scenario
    near = near_scenario(pl, all_scenarios(name), cfg, k=3.0)
    assert near.mean() < 0.1


def test_training_p_env_one_spread_exceeds_p_env_zero():
    far = placer("room", p_env=1.0).training(np.random.default_rng(5), N)
    near = placer("room", p_env=0.0).training(np.random.default_rng(5), N)
    width = get_layout("room").bounds[2] - get_layout("room").bounds[0]
    assert far.human[:, 0].std() > width / 5
    assert far.human[:, 0].std() > 2 * near.human[:, 0].std()


@pytest.mark.parametrize("name", LAYOUTS)
@pytest.mark.parametrize("method", ["random", "around_scenarios", "training"])
def test_same_seed_same_placements(name, method):
    p = placer(name)
    a = getattr(p, method)(np.random.default_rng(123), 200)
    b = getattr(p, method)(np.random.default_rng(123), 200)
    for x, y in zip(a, b, strict=True):
        np.testing.assert_array_equal(x, y)
    c = getattr(p, method)(np.random.default_rng(124), 200)
    assert not np.array_equal(a.human, c.human)


@pytest.mark.parametrize("name", LAYOUTS)
@pytest.mark.parametrize("min_goal_distance", [1.0, 2.5])
def test_random_goal_far_from_robot(name, min_goal_distance):
    p = placer(name, min_goal_distance=min_goal_distance)
    pl = p.random(np.random.default_rng(6), N)
    assert np.all(disc_disc_distance(pl.goal, pl.robot) >= min_goal_distance)
    assert p.valid(pl).all()


def test_zero_episodes():
    p = placer("room")
    for method in (p.random, p.around_scenarios, p.training):
        check_shapes(method(np.random.default_rng(0), 0), 0)


def test_training_p_env_mix():
    # with p_env = 0.5 roughly half the episodes are around a scenario
    p = placer("room", p_env=0.5)
    pl = p.training(np.random.default_rng(8), N)
    near = near_scenario(pl, all_scenarios("room"), p.config, k=6.0).mean()
    assert 0.35 < near < 0.7
