"""Observation and collision sensing: the numpy backend and the interface both backends share.

Observation (robot-centric, seed paper "Observation space"), one row per env, float:

=========  ============================================================  =======
index      quantity                                                      unit
=========  ============================================================  =======
0          d_H: centre distance robot - human                            m
1          delta alpha_H: bearing of the human centre                    rad
2          delta alpha_G: bearing of the goal                            rad
3          delta psi_RH: human body yaw relative to the robot heading    rad
4 + 2i     d_Oi: distance from the robot centre to obstacle i            m
5 + 2i     delta alpha_Oi: bearing of obstacle i's closest point         rad
=========  ============================================================  =======

(decision) Angles are wrapped radians in [-pi, pi) (the paper's quantities as they are, not
sin/cos pairs); bearings are measured from the robot's heading, counter-clockwise positive.
(decision) d_Oi is measured from the robot *centre* to the obstacle surface (0 inside), so a
collision is d_Oi < robot radius; d_H is centre to centre, so a collision is
d_H < robot radius + human radius. The observation size is 4 + 2 M for M obstacles.
"""

from __future__ import annotations

from typing import NamedTuple, Protocol

import numpy as np

from sim.config import NavConfig
from sim.geometry import Boxes, wrap_angle
from sim.layout import Layout
from sim.robot import ROBOT_RADIUS


class Sensing(NamedTuple):
    """What a backend reports for N robots."""

    obs: np.ndarray  # (N, 4 + 2M) float64, see the module docstring
    collided: np.ndarray  # (N,) bool: touching a wall, furniture or the human


class Backend(Protocol):
    """Sensing backend: numpy (vectorised, training) or pybullet (physics reference)."""

    layout: Layout

    def sense(self, robot: np.ndarray, human: np.ndarray, goal: np.ndarray) -> Sensing:
        """Observe N robots ``(N, 3)`` with their humans ``(N, 3)`` and goals ``(N, 2)``."""
        ...

    def close(self) -> None: ...


def obs_dim(layout: Layout) -> int:
    """Observation size for a layout: 4 + 2 per obstacle."""
    return 4 + 2 * layout.n_obstacles


def observation_names(layout: Layout) -> list[str]:
    """Names of the observation entries, in order."""
    names = ["d_human", "bearing_human", "bearing_goal", "human_yaw_rel"]
    for o in layout.obstacle_names:
        names += [f"d_{o}", f"bearing_{o}"]
    return names


def observation_bounds(layout: Layout) -> tuple[np.ndarray, np.ndarray]:
    """Low/high bounds for the observation Box: distances in [0, 2 (diagonal + 1)]."""
    far = 2.0 * (layout.diagonal + 1.0)
    low = np.full(obs_dim(layout), -np.pi)
    high = np.full(obs_dim(layout), np.pi)
    dist_idx = [0] + [4 + 2 * i for i in range(layout.n_obstacles)]
    low[dist_idx], high[dist_idx] = 0.0, far
    return low, high


def assemble(robot: np.ndarray, human: np.ndarray, goal: np.ndarray, d_obs: np.ndarray,
             dx_obs: np.ndarray, dy_obs: np.ndarray, out: np.ndarray | None = None) -> np.ndarray:
    """Build observations from poses and per-obstacle nearest-point vectors.

    Both backends call this, so the two differ only in how they measure the obstacles.
    """
    n = robot.shape[0]
    m = d_obs.shape[1]
    if out is None:
        out = np.empty((n, 4 + 2 * m))
    yaw = robot[:, 2]
    hx, hy = human[:, 0] - robot[:, 0], human[:, 1] - robot[:, 1]
    out[:, 0] = np.hypot(hx, hy)
    out[:, 1] = np.arctan2(hy, hx) - yaw
    out[:, 2] = np.arctan2(goal[:, 1] - robot[:, 1], goal[:, 0] - robot[:, 0]) - yaw
    out[:, 3] = human[:, 2] - yaw
    out[:, 4::2] = d_obs
    out[:, 5::2] = np.arctan2(dy_obs, dx_obs) - yaw[:, None]
    out[:, 1:4] = wrap_angle(out[:, 1:4])
    out[:, 5::2] = wrap_angle(out[:, 5::2])
    return out


def collided_from(obs: np.ndarray, config: NavConfig) -> np.ndarray:
    """Collision flags from an observation block (d_H and every d_Oi)."""
    return (obs[:, 0] < ROBOT_RADIUS + config.human_radius) | (
        obs[:, 4::2].min(axis=1) < ROBOT_RADIUS
    )


class NumpyBackend:
    """Vectorised kinematic sensing: N envs in one call, no physics engine."""

    def __init__(self, layout: Layout, config: NavConfig) -> None:
        self.layout = layout
        self.config = config
        self.boxes = Boxes.from_layout(layout)

    def sense(self, robot: np.ndarray, human: np.ndarray, goal: np.ndarray) -> Sensing:
        d, dx, dy = self.boxes.nearest(robot[:, :2])
        obs = assemble(robot, human, goal, d, dx, dy)
        return Sensing(obs, collided_from(obs, self.config))

    def close(self) -> None:
        """Nothing to release."""
