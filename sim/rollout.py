"""Rollouts of any controller: many deterministic episodes at once (evaluation, the player).

A **controller** maps N episodes to N actions ``(v, omega)``. A learned policy reads the
observation (a plain callable, :data:`Policy`); a planner reads the world state (poses, goal,
layout: :class:`~sim.world.WorldState`). Both run through :func:`rollout` in the same batched
world, so both get the same kinematics, the same 5 Hz step and the same speed cap (the world
clips every action to the action bounds).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Protocol, runtime_checkable

import numpy as np

from sim.config import NavConfig
from sim.layout import Layout
from sim.placement import Placement
from sim.world import OUTCOME_NAMES, RUNNING, NavWorld, WorldState

Policy = Callable[[np.ndarray], np.ndarray]  # (N, D) float32 observations -> (N, 2) (v, omega)


@runtime_checkable
class Controller(Protocol):
    """Anything that drives N robots: ``reset`` once per rollout, then ``act`` every step."""

    def reset(self, state: WorldState) -> None:
        """Called with the start state, before the first ``act``."""
        ...

    def act(self, obs: np.ndarray, state: WorldState) -> np.ndarray:
        """``(N, 2)`` actions (v m/s, omega rad/s) for ``(N, D)`` float32 observations and
        the world state of the same N episodes; a controller reads whichever it needs."""
        ...


@dataclass(frozen=True)
class PolicyController:
    """A learned policy as a controller: it reads only the observation."""

    policy: Policy

    def reset(self, state: WorldState) -> None:
        """A policy keeps no state between episodes."""

    def act(self, obs: np.ndarray, state: WorldState) -> np.ndarray:
        return self.policy(obs)


def as_controller(controller: Controller | Policy) -> Controller:
    """``controller`` itself, or a plain observation -> action callable wrapped as one."""
    if isinstance(controller, Controller):
        return controller
    if callable(controller):
        return PolicyController(controller)
    raise TypeError(f"a controller needs reset(state) and act(obs, state), or is a callable "
                    f"obs -> action; got {type(controller).__name__}")


@dataclass(frozen=True, eq=False)
class Rollouts:
    """N finished episodes."""

    outcomes: list[str]  # success / collision / timeout
    returns: np.ndarray  # (N,)
    lengths: np.ndarray  # (N,) steps
    paths: list[np.ndarray]  # per episode (steps + 1, 3) robot poses
    actions: list[np.ndarray]  # per episode (steps, 2) applied (v, omega)
    humans: np.ndarray  # (N, 3)
    goals: np.ndarray  # (N, 2)

    def rate(self, outcome: str) -> float:
        return float(np.mean([o == outcome for o in self.outcomes])) if self.outcomes else 0.0


def rollout(layout: Layout, controller: Controller | Policy, placement: Placement, *,
            config: NavConfig | None = None, backend: str = "numpy") -> Rollouts:
    """Run ``controller`` from each placement until every episode ends (goal, collision,
    time-out).

    Episodes that end keep being stepped with their last state frozen out of the record, so all
    N run in one batched world.

    Args:
        layout: the layout. controller: a :class:`Controller` or a :data:`Policy`.
        placement: the N start placements. config / backend: as for
            :class:`~sim.world.NavWorld`.
    """
    control = as_controller(controller)
    n = len(placement.robot)
    world = NavWorld(layout, n, config=config, backend=backend)
    try:
        obs = world.place(np.arange(n), placement)
        control.reset(world.state())
        poses = [world.robot.copy()]
        acts = []
        outcome = np.full(n, RUNNING, dtype=np.int8)
        returns = np.zeros(n)
        lengths = np.zeros(n, dtype=np.int64)
        while (outcome == RUNNING).any():
            running = outcome == RUNNING
            action = np.asarray(control.act(obs.astype(np.float32), world.state()),
                                dtype=np.float64)
            res = world.step(action)
            acts.append(world.velocity.copy())  # what was applied (bounds, acceleration limits)
            poses.append(world.robot.copy())
            returns[running] += res.reward[running]
            lengths[running] += 1
            outcome[running] = res.outcome[running]
            obs = res.obs
    finally:
        world.close()
    poses_a, acts_a = np.stack(poses), np.stack(acts)
    return Rollouts(
        outcomes=[OUTCOME_NAMES[int(o)] for o in outcome], returns=returns, lengths=lengths,
        paths=[poses_a[: lengths[i] + 1, i] for i in range(n)],
        actions=[acts_a[: lengths[i], i] for i in range(n)],
        humans=placement.human.copy(), goals=placement.goal.copy())
