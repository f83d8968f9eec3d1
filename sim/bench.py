"""Environment throughput benchmark (``navstudy bench env``).

Steps the batched numpy env at several N and the pybullet backend with uniformly random actions
(the pre-fill workload: short episodes, frequent resets, resets included in the time).
"""

from __future__ import annotations

import time

import numpy as np

from sim.env import BatchNavEnv


def _rate(env: BatchNavEnv, actions: np.ndarray, min_seconds: float) -> tuple[float, int]:
    """Env-steps per second over whole passes through ``actions`` for at least min_seconds."""
    env.reset(seed=0)
    env.step(actions[0])  # warm-up
    steps, t0 = 0, time.perf_counter()
    while True:
        for a in actions:
            env.step(a)
        steps += len(actions) * env.num_envs
        elapsed = time.perf_counter() - t0
        if elapsed >= min_seconds:
            return steps / elapsed, steps


def bench_env(layouts: tuple[str, ...] = ("corridor", "room"), sizes: tuple[int, ...] = (1, 64,
              1024), min_seconds: float = 1.0, seed: int = 0) -> list[dict]:
    """Rows ``{layout, backend, num_envs, steps_per_s, steps}`` for every layout and size."""
    rows = []
    rng = np.random.default_rng(seed)
    for layout in layouts:
        for backend, ns in (("numpy", sizes), ("bullet", (1,))):
            for n in ns:
                env = BatchNavEnv(layout, n, seed=seed, backend=backend)
                actions = rng.uniform(env.single_action_space.low, env.single_action_space.high,
                                      size=(100, n, 2))
                rate, steps = _rate(env, actions, min_seconds)
                env.close()
                rows.append({"layout": layout, "backend": backend, "num_envs": n,
                             "steps_per_s": round(rate, 1), "steps": steps})
    return rows
