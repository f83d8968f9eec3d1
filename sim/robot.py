"""Turtlebot 2 differential-drive kinematics at the study's control frequency.

The seed paper gives the robot (a Turtlebot 2), the kinematic model v = K/2 (u_r + u_l),
omega = K/L (u_r - u_l) and the 5 Hz control rate. The dimensions are the Kobuki base's datasheet
values, not numbers from the paper: disc radius 0.176 m, wheel radius K = 0.035 m, wheel
separation L = 0.23 m.
"""

from __future__ import annotations

import numpy as np

from sim.geometry import wrap_angle

ROBOT_RADIUS = 0.176  # m, Turtlebot 2 collision disc
ROBOT_HEIGHT = 0.109  # m, the collision cylinder's height (the pybullet backend, the scene)
WHEEL_RADIUS = 0.035  # m, K
WHEEL_SEPARATION = 0.23  # m, L
CONTROL_HZ = 5.0  # f
DT = 1.0 / CONTROL_HZ  # s per step

# (decision) action bounds: forward only, at most the fastest demo speed; |omega| <= 1 rad/s.
V_MIN, V_MAX = 0.0, 0.25  # m/s
OMEGA_MAX = 1.0  # rad/s
ACTION_LOW = np.array([V_MIN, -OMEGA_MAX], dtype=np.float64)
ACTION_HIGH = np.array([V_MAX, OMEGA_MAX], dtype=np.float64)


def wheel_speeds(v: np.ndarray, omega: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Wheel angular speeds ``(u_r, u_l)`` in rad/s for body velocities ``(v, omega)``."""
    v, omega = np.asarray(v, dtype=np.float64), np.asarray(omega, dtype=np.float64)
    return (v / WHEEL_RADIUS + omega * WHEEL_SEPARATION / (2 * WHEEL_RADIUS),
            v / WHEEL_RADIUS - omega * WHEEL_SEPARATION / (2 * WHEEL_RADIUS))


def body_velocity(u_r: np.ndarray, u_l: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Body velocities ``(v, omega)`` for wheel speeds: v = K/2 (u_r + u_l), w = K/L (u_r - u_l)."""
    u_r, u_l = np.asarray(u_r, dtype=np.float64), np.asarray(u_l, dtype=np.float64)
    return WHEEL_RADIUS / 2 * (u_r + u_l), WHEEL_RADIUS / WHEEL_SEPARATION * (u_r - u_l)


def integrate(pose: np.ndarray, v: np.ndarray, omega: np.ndarray, dt: float = DT) -> np.ndarray:
    """Advance poses ``(..., 3)`` = (x, y, yaw) by constant ``(v, omega)`` for ``dt``.

    Exact for a differential drive: the robot moves on a circular arc of radius v/omega (the
    relation v/omega = Delta d / Delta alpha the demonstration processing relies on). Written
    as the arc's chord, ``v dt sinc(omega dt / 2)`` along the mid heading, so omega -> 0 needs no
    special case. Yaw is returned wrapped to [-pi, pi).
    """
    pose = np.asarray(pose, dtype=np.float64)
    half = 0.5 * np.asarray(omega, dtype=np.float64) * dt
    chord = np.asarray(v, dtype=np.float64) * dt * np.sinc(half / np.pi)
    mid = pose[..., 2] + half
    out = np.empty(np.broadcast_shapes(pose.shape, np.shape(mid) + (3,)))
    out[..., 0] = pose[..., 0] + chord * np.cos(mid)
    out[..., 1] = pose[..., 1] + chord * np.sin(mid)
    out[..., 2] = wrap_angle(pose[..., 2] + 2 * half)
    return out
