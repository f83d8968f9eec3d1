"""Stable-Baselines3 TD3 runs on navstudy/Nav-v0 unchanged (the env is a plain Gymnasium env)."""

import gymnasium as gym
import numpy as np
import pytest

import sim

sb3 = pytest.importorskip("stable_baselines3")


def test_sb3_td3_runs_300_learning_steps():
    env = gym.make(sim.ENV_ID, layout="room")
    model = sb3.TD3("MlpPolicy", env, learning_starts=100, train_freq=1, batch_size=32,
                    policy_kwargs={"net_arch": [64, 64]}, seed=0, device="cpu")
    model.learn(total_timesteps=300)
    assert model.num_timesteps == 300
    assert model.replay_buffer.size() == 300
    assert model._n_updates == 200  # one gradient step per env step after 100 random steps
    action, _ = model.predict(env.reset(seed=1)[0], deterministic=True)
    assert env.action_space.contains(action.astype(np.float32))
    env.close()
