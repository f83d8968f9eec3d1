"""Tests for sim.robot (differential-drive kinematics) and sim.config (NavConfig validation)."""

import math

import numpy as np
import pytest

from sim.config import NavConfig
from sim.robot import (
    DT,
    WHEEL_RADIUS,
    WHEEL_SEPARATION,
    body_velocity,
    integrate,
    wheel_speeds,
)

PI = math.pi
K, L = 0.035, 0.23  # wheel radius and separation of the Turtlebot 2 (seed paper)


def euler(pose, v, omega, dt, steps=1000):
    """Fine integration of x' = v cos(yaw), y' = v sin(yaw), yaw' = omega.

    Euler sub-steps that use the heading at each sub-step's midpoint (so the error is
    O(dt^2 / steps^2), far below the tolerance); vectorised like ``integrate``.
    """
    pose = np.array(pose, dtype=np.float64)
    x, y, yaw = pose[..., 0].copy(), pose[..., 1].copy(), pose[..., 2].copy()
    h = dt / steps
    for _ in range(steps):
        mid = yaw + 0.5 * omega * h
        x = x + v * h * np.cos(mid)
        y = y + v * h * np.sin(mid)
        yaw = yaw + omega * h
    return np.stack([x, y, yaw], axis=-1)


def assert_pose_close(got, want, atol):
    got, want = np.asarray(got), np.asarray(want)
    np.testing.assert_allclose(got[..., :2], want[..., :2], atol=atol, rtol=0)
    dyaw = (got[..., 2] - want[..., 2] + PI) % (2 * PI) - PI
    np.testing.assert_allclose(dyaw, 0.0, atol=atol)


def test_constants():
    assert WHEEL_RADIUS == K
    assert WHEEL_SEPARATION == L
    assert DT == pytest.approx(0.2)


# -- integrate -------------------------------------------------------------------------------


def test_integrate_straight():
    out = integrate(np.array([0.0, 0.0, 0.0]), 0.2, 0.0, dt=0.2)
    np.testing.assert_allclose(out, [0.04, 0.0, 0.0], atol=1e-12)


def test_integrate_straight_along_heading():
    yaw = 0.7
    out = integrate(np.array([1.0, 2.0, yaw]), 0.2, 0.0, dt=0.2)
    np.testing.assert_allclose(out, [1.0 + 0.04 * math.cos(yaw), 2.0 + 0.04 * math.sin(yaw), yaw],
                               atol=1e-12)


def test_integrate_default_dt():
    out = integrate(np.array([0.0, 0.0, PI / 2]), 0.25, 0.0)
    np.testing.assert_allclose(out, [0.0, 0.25 * DT, PI / 2], atol=1e-12)


@pytest.mark.parametrize("omega", [1.0, -1.0, 0.3])
def test_integrate_pure_rotation(omega):
    out = integrate(np.array([1.5, -0.5, 0.2]), 0.0, omega, dt=0.2)
    np.testing.assert_allclose(out, [1.5, -0.5, 0.2 + 0.2 * omega], atol=1e-12)


@pytest.mark.parametrize("sign", [1.0, -1.0])
def test_integrate_quarter_circle(sign):
    # radius r, turning through pi/2 in dt: from the origin facing +x, the arc's centre is at
    # (0, sign * r), so the robot ends at (r, sign * r) facing sign * pi/2
    r, dt = 0.5, 1.0
    omega = sign * (PI / 2) / dt
    out = integrate(np.array([0.0, 0.0, 0.0]), r * abs(omega), omega, dt=dt)
    np.testing.assert_allclose(out, [r, sign * r, sign * PI / 2], atol=1e-12)


def test_integrate_quarter_circle_rotated_start():
    # the same quarter circle from (1, 1) facing +y (turning left): centre (0, 1), end (0, 2)
    r, omega = 1.0, PI / 2
    out = integrate(np.array([1.0, 1.0, PI / 2]), r * omega, omega, dt=1.0)
    np.testing.assert_allclose(out, [0.0, 2.0, -PI], atol=1e-12)  # pi wraps to -pi


@pytest.mark.parametrize(
    ("v", "omega", "dt"),
    [(0.25, 1.0, DT), (0.1, -0.7, DT), (0.2, 1e-9, DT), (0.25, 0.05, DT), (0.3, 2.5, 0.5),
     (-0.2, 0.8, DT)],
)
def test_integrate_matches_fine_euler(v, omega, dt):
    pose = np.array([0.3, -1.2, 2.9])
    assert_pose_close(integrate(pose, v, omega, dt=dt), euler(pose, v, omega, dt), atol=1e-6)


def test_integrate_vectorised():
    rng = np.random.default_rng(0)
    n = 64
    poses = np.column_stack([rng.uniform(-3, 3, (n, 2)), rng.uniform(-PI, PI, n)])
    v = rng.uniform(0.0, 0.25, n)
    omega = rng.uniform(-1.0, 1.0, n)
    out = integrate(poses, v, omega)
    assert out.shape == (n, 3)
    for i in range(n):
        np.testing.assert_allclose(out[i], integrate(poses[i], v[i], omega[i]), atol=1e-15)
    assert_pose_close(out, euler(poses, v, omega, DT), atol=1e-6)
    # scalar velocities broadcast over the poses
    same = integrate(poses, 0.1, -0.5)
    assert same.shape == (n, 3)
    assert_pose_close(same, euler(poses, 0.1, -0.5, DT), atol=1e-6)
    # batches of batches
    grid = integrate(poses.reshape(4, 16, 3), v.reshape(4, 16), omega.reshape(4, 16))
    np.testing.assert_allclose(grid.reshape(n, 3), out, atol=1e-15)


def test_integrate_wraps_yaw():
    out = integrate(np.array([0.0, 0.0, 3.0]), 0.0, 1.0, dt=0.2)
    assert out[2] == pytest.approx(3.2 - 2 * PI)
    out = integrate(np.array([0.0, 0.0, -3.0]), 0.0, -1.0, dt=0.2)
    assert out[2] == pytest.approx(-3.2 + 2 * PI)
    rng = np.random.default_rng(1)
    poses = np.column_stack([np.zeros((200, 2)), rng.uniform(-20, 20, 200)])
    out = integrate(poses, 0.1, rng.uniform(-5, 5, 200), dt=0.5)
    assert np.all((out[:, 2] >= -PI) & (out[:, 2] < PI))


@pytest.mark.parametrize("yaw", [np.nextafter(-PI, -np.inf), -PI, np.nextafter(-PI, 0.0)])
def test_integrate_yaw_near_minus_pi_stays_in_range(yaw):
    out = float(integrate(np.array([0.0, 0.0, yaw]), 0.0, 0.0)[2])
    assert -PI <= out < PI


def test_integrate_yaw_just_below_pi_stays_in_range():
    out = float(integrate(np.array([0.0, 0.0, np.nextafter(PI, 0.0)]), 0.0, 0.0)[2])
    assert -PI <= out < PI


# -- wheel speeds ----------------------------------------------------------------------------


def test_body_velocity_formula():
    u_r, u_l = np.array([10.0, 1.0, 4.0, -3.0]), np.array([10.0, -1.0, 2.0, 5.0])
    v, omega = body_velocity(u_r, u_l)
    np.testing.assert_allclose(v, K / 2 * (u_r + u_l), atol=1e-15)
    np.testing.assert_allclose(omega, K / L * (u_r - u_l), atol=1e-15)
    assert v[0] == pytest.approx(0.35)
    assert omega[0] == pytest.approx(0.0)
    assert v[1] == pytest.approx(0.0)
    assert omega[1] == pytest.approx(2 * K / L)


def test_wheel_speeds_hand_cases():
    u_r, u_l = wheel_speeds(0.35, 0.0)
    assert float(u_r) == pytest.approx(10.0)
    assert float(u_l) == pytest.approx(10.0)
    u_r, u_l = wheel_speeds(0.0, 2 * K / L)
    assert float(u_r) == pytest.approx(1.0)
    assert float(u_l) == pytest.approx(-1.0)


def test_wheel_speeds_and_body_velocity_are_inverses():
    rng = np.random.default_rng(2)
    v = rng.uniform(-0.5, 0.5, 100)
    omega = rng.uniform(-2.0, 2.0, 100)
    u_r, u_l = wheel_speeds(v, omega)
    assert u_r.shape == u_l.shape == (100,)
    v2, omega2 = body_velocity(u_r, u_l)
    np.testing.assert_allclose(v2, v, atol=1e-12)
    np.testing.assert_allclose(omega2, omega, atol=1e-12)
    u_r, u_l = rng.uniform(-10, 10, (2, 100))
    u_r2, u_l2 = wheel_speeds(*body_velocity(u_r, u_l))
    np.testing.assert_allclose(u_r2, u_r, atol=1e-12)
    np.testing.assert_allclose(u_l2, u_l, atol=1e-12)


# -- NavConfig -------------------------------------------------------------------------------


@pytest.mark.parametrize("p_env", [-0.01, 1.01, 2.0])
def test_navconfig_rejects_p_env(p_env):
    with pytest.raises(ValueError, match=r"p_env must lie in \[0, 1\]"):
        NavConfig(p_env=p_env)


@pytest.mark.parametrize("p_env", [0.0, 1.0, 0.5])
def test_navconfig_accepts_p_env_bounds(p_env):
    assert NavConfig(p_env=p_env).p_env == p_env


@pytest.mark.parametrize("max_steps", [0, -5])
def test_navconfig_rejects_max_steps(max_steps):
    with pytest.raises(ValueError, match="max_steps must be >= 1"):
        NavConfig(max_steps=max_steps)


def test_navconfig_rejects_changes_too():
    with pytest.raises(ValueError, match="p_env"):
        NavConfig().with_(p_env=1.5)


def test_navconfig_from_dict_rejects_unknown_fields():
    with pytest.raises(ValueError, match="unknown NavConfig field") as err:
        NavConfig.from_dict({"p_env": 0.5, "bogus": 1, "alpha_x": 2})
    msg = str(err.value)
    assert "bogus" in msg
    assert "alpha_x" in msg
    assert "p_env" not in msg


def test_navconfig_dict_round_trip():
    cfg = NavConfig(p_env=0.7, max_steps=50)
    assert NavConfig.from_dict(cfg.to_dict()) == cfg
    assert NavConfig.from_dict({}) == NavConfig()
