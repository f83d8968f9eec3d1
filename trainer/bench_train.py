"""`navstudy bench train`: our TD3+BC update against Stable-Baselines3 TD3's, in one run.

Both learners get the same networks (3 x 256 actor and twin critics), the same batch size
(128: our 64 demo + 64 experience, SB3's 128 from its buffer), the same observation size and
synthetic data; both update the critics every step and the actor every 2nd. Reported per
row: updates/s of each, their ratio, the matmul peak of this machine measured in the same run
(fp32, all threads) and the fraction of it our update reaches.

Only single-agent rows (E = 1) exist so far; batched agents (E = 8, 48) are future work.
"""

from __future__ import annotations

import time

import numpy as np
import torch

from trainer.config import TrainConfig
from trainer.td3bc import TD3BC, Batch

OBS_DIM = 14  # the room layout's observation size


def update_flops(obs_dim: int, hidden: tuple[int, ...], batch: int, policy_delay: int) -> float:
    """Multiply-add FLOPs of one TD3+BC update (forward + backward ~ 3x forward)."""
    def mlp(n_in: int, n_out: int) -> float:
        dims = [n_in, *hidden, n_out]
        return sum(2.0 * a * b for a, b in zip(dims[:-1], dims[1:], strict=True)) * batch

    critic = 2 * mlp(obs_dim + 2, 1)  # twin critics
    target = mlp(obs_dim, 2) + critic  # target actor + target critics, forward only
    critic_step = 3 * critic + target
    actor_step = 3 * (mlp(obs_dim, 2) + critic / 2)  # actor through Q1
    return critic_step + actor_step / policy_delay


def peak_gflops(seconds: float = 1.0) -> float:
    """fp32 matmul GFLOP/s of this machine with torch's current threads (1024^2 matmuls)."""
    a, b = torch.randn(1024, 1024), torch.randn(1024, 1024)
    for _ in range(3):
        a @ b
    n, t0 = 0, time.perf_counter()
    while time.perf_counter() - t0 < seconds:
        a @ b
        n += 1
    return 2 * 1024**3 * n / (time.perf_counter() - t0) / 1e9


def _ours(steps: int, seed: int) -> float:
    cfg = TrainConfig(seed=seed)
    agent = TD3BC(OBS_DIM, cfg)
    g = torch.Generator().manual_seed(seed)
    n = cfg.batch_demo + cfg.batch_exp
    batch = Batch(torch.randn(n, OBS_DIM, generator=g), torch.rand(n, 2, generator=g) * 2 - 1,
                  torch.randn(n, generator=g), torch.randn(n, OBS_DIM, generator=g),
                  torch.ones(n), cfg.batch_demo)
    noise = torch.randn(n, 2, generator=g)
    for _ in range(20):
        agent.update(batch, noise)
    t0 = time.perf_counter()
    for _ in range(steps):
        agent.update(batch, noise)
    return steps / (time.perf_counter() - t0)


def _sb3(steps: int, seed: int) -> float:
    import gymnasium as gym
    from stable_baselines3 import TD3

    import sim

    env = gym.make(sim.ENV_ID, layout="room")
    model = TD3("MlpPolicy", env, batch_size=128, learning_starts=0, seed=seed, device="cpu",
                policy_kwargs={"net_arch": [256, 256, 256]}, verbose=0)
    rng = np.random.default_rng(seed)
    buf = model.replay_buffer
    for _ in range(2048):
        obs = rng.normal(size=(1, OBS_DIM)).astype(np.float32)
        buf.add(obs, obs, rng.uniform(-1, 1, (1, 2)).astype(np.float32), np.zeros(1),
                np.zeros(1), [{}])
    model._setup_learn(total_timesteps=1)
    model.train(gradient_steps=20, batch_size=128)  # warm-up
    t0 = time.perf_counter()
    model.train(gradient_steps=steps, batch_size=128)
    return steps / (time.perf_counter() - t0)


def bench_train(steps: int = 300, seed: int = 0) -> dict:
    """Rows for E = 1 (fp32) plus the whole-study estimate (48 policies x 800 k updates)."""
    cfg = TrainConfig()
    peak = peak_gflops()
    ours = _ours(steps, seed)
    sb3 = _sb3(steps, seed)
    flops = update_flops(OBS_DIM, cfg.hidden, cfg.batch_demo + cfg.batch_exp, cfg.policy_delay)
    row = {"agents": 1, "precision": "fp32", "ours_updates_per_s": round(ours, 1),
           "sb3_updates_per_s": round(sb3, 1), "ratio": round(ours / sb3, 2),
           "peak_gflops": round(peak, 1),
           "peak_fraction": round(ours * flops / 1e9 / peak, 3),
           "agent_updates_per_s": round(ours, 1)}
    study_updates = 48 * cfg.epochs * cfg.updates_per_epoch
    return {"benchmark": "train", "threads": torch.get_num_threads(),
            "gflop_per_update": round(flops / 1e9, 3), "rows": [row],
            "study_estimate_hours": round(study_updates / ours / 3600, 1),
            "note": "single agent only; batched agents (E = 8, 48) are not implemented yet"}
