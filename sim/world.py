"""The navigation task for N robots at once: state, step, reward and termination.

Both the Gymnasium env (N = 1) and the batched training env drive this one implementation, with
either sensing backend. Reward and termination (seed paper, "Reward"): collision -5 and the episode
ends; reaching the goal ends the episode and pays ``goal_reward`` (+5) only when
``demo_goal_reward`` is set (demonstration transitions), 0 otherwise; not reaching the goal within
``max_steps`` (300) pays -2.5 and ends the episode as a time-out. Leaving the layout's bounds counts
as a collision (decision). A step that both collides and reaches the goal is a collision.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from sim.config import NavConfig
from sim.geometry import disc_disc_distance, wrap_angle
from sim.layout import Layout, resolve_layout
from sim.placement import Placement, Placer, scenario_placement
from sim.robot import ACTION_HIGH, ACTION_LOW, DT, integrate
from sim.sensing import Backend, NumpyBackend, obs_dim

RUNNING, SUCCESS, COLLISION, TIMEOUT = 0, 1, 2, 3
OUTCOME_NAMES = {RUNNING: "running", SUCCESS: "success", COLLISION: "collision",
                 TIMEOUT: "timeout"}


def make_backend(name: str, layout: Layout, config: NavConfig) -> Backend:
    """Create a sensing backend by name: ``numpy`` or ``bullet``."""
    if name == "numpy":
        return NumpyBackend(layout, config)
    if name in ("bullet", "pybullet"):
        from sim.bullet import BulletBackend  # pybullet is loaded only when asked for

        return BulletBackend(layout, config)
    raise ValueError(f"unknown backend {name!r}; use 'numpy' or 'bullet'")


class StepResult(NamedTuple):
    """Result of one step of N envs (before any reset)."""

    obs: np.ndarray  # (N, D) float64 observation after the step
    reward: np.ndarray  # (N,) float64
    terminated: np.ndarray  # (N,) bool: collision or goal
    truncated: np.ndarray  # (N,) bool: time-out
    outcome: np.ndarray  # (N,) int8: RUNNING, SUCCESS, COLLISION or TIMEOUT


@dataclass(frozen=True, eq=False)
class WorldState:
    """What a planner reads of N episodes: the layout and every pose (copies, metres, radians).

    Attributes:
        layout: the static world (obstacles as boxes, bounds).
        robot: ``(N, 3)`` robot poses (x, y, yaw). human: ``(N, 3)`` human poses (x, y, facing).
        goal: ``(N, 2)`` goals. steps: ``(N,)`` steps taken in each episode.
    """

    layout: Layout
    robot: np.ndarray
    human: np.ndarray
    goal: np.ndarray
    steps: np.ndarray


class NavWorld:
    """State of N navigation episodes in one layout.

    Args:
        layout: layout name or :class:`~sim.layout.Layout`.
        num_envs: N.
        config: task numbers; defaults to the paper's.
        backend: ``numpy`` (vectorised) or ``bullet`` (pybullet DIRECT reference).
    """

    def __init__(self, layout: str | Layout, num_envs: int = 1, *,
                 config: NavConfig | None = None, backend: str = "numpy") -> None:
        if int(num_envs) < 1:
            raise ValueError(f"num_envs must be >= 1, got {num_envs}")
        self.layout = resolve_layout(layout)
        self.config = config or NavConfig()
        self.n = int(num_envs)
        self.backend = make_backend(backend, self.layout, self.config)
        self.placer = Placer(self.layout, self.config)
        self.obs_dim = obs_dim(self.layout)
        self.robot = np.zeros((self.n, 3))
        self.human = np.zeros((self.n, 3))
        self.goal = np.zeros((self.n, 2))
        self.steps = np.zeros(self.n, dtype=np.int64)
        self.obs = np.zeros((self.n, self.obs_dim))
        self.velocity = np.zeros((self.n, 2))  # the (v, omega) applied in the last step
        limits = (self.config.max_linear_accel, self.config.max_angular_accel)
        self._dv_max = (None if limits == (None, None) else
                        np.array([np.inf if a is None else a * DT for a in limits]))

    def place(self, idx: np.ndarray, placement: Placement) -> np.ndarray:
        """Put episodes ``idx`` at ``placement`` and return their observations."""
        self.robot[idx] = placement.robot
        self.robot[idx, 2] = wrap_angle(self.robot[idx, 2])
        self.human[idx] = placement.human
        self.human[idx, 2] = wrap_angle(self.human[idx, 2])
        self.goal[idx] = placement.goal
        self.steps[idx] = 0
        self.velocity[idx] = 0.0  # every episode starts at rest
        sens = self.backend.sense(self.robot[idx], self.human[idx], self.goal[idx])
        self.obs[idx] = sens.obs
        return sens.obs

    def reset(self, idx: np.ndarray, rng: np.random.Generator,
              scenario: int | None = None) -> np.ndarray:
        """Start new episodes: a training placement, or exactly ``scenario`` when given."""
        idx = np.asarray(idx, dtype=np.int64)
        if scenario is None:
            placement = self.placer.training(rng, len(idx))
        else:
            placement = scenario_placement(self.layout, [scenario] * len(idx))
        return self.place(idx, placement)

    def state(self) -> WorldState:
        """A snapshot of every episode's poses, for controllers that read the world."""
        return WorldState(self.layout, self.robot.copy(), self.human.copy(), self.goal.copy(),
                          self.steps.copy())

    def step(self, action: np.ndarray) -> StepResult:
        """Apply ``(N, 2)`` actions (v, omega), clipped to the action bounds, for one 1/5 s.

        With acceleration limits (``NavConfig.max_linear_accel`` / ``max_angular_accel``) the
        applied velocity moves from the last step's towards the command by at most limit x dt.
        """
        a = np.clip(np.asarray(action, dtype=np.float64).reshape(self.n, 2), ACTION_LOW,
                    ACTION_HIGH)
        if self._dv_max is not None:
            a = self.velocity + np.clip(a - self.velocity, -self._dv_max, self._dv_max)
        self.velocity = a
        self.robot = integrate(self.robot, a[:, 0], a[:, 1])
        self.steps += 1
        sens = self.backend.sense(self.robot, self.human, self.goal)
        c = self.config
        collided = sens.collided | ~self.layout.contains(self.robot[:, :2])
        reached = ~collided & (disc_disc_distance(self.robot, self.goal) <= c.goal_radius)
        timeout = ~collided & ~reached & (self.steps >= c.max_steps)
        outcome = np.where(collided, COLLISION,
                           np.where(reached, SUCCESS, np.where(timeout, TIMEOUT, RUNNING)))
        reward = (collided * c.collision_reward + timeout * c.timeout_reward
                  + reached * (c.goal_reward if c.demo_goal_reward else 0.0))
        self.obs = sens.obs
        return StepResult(sens.obs, reward, collided | reached, timeout, outcome.astype(np.int8))

    def close(self) -> None:
        self.backend.close()
