"""The learner (trainer.td3bc) and its configuration (trainer.config).

Shapes and action scaling, the behavioural-cloning term (demo rows only), the lambda and
learning-rate schedule, the presets and ``with_overrides``.
"""

from __future__ import annotations

import io
import json
from dataclasses import fields

import numpy as np
import pytest
import torch

from sim.layout import get_layout
from sim.sensing import obs_dim
from trainer.config import PRESETS, TrainConfig, preset
from trainer.td3bc import TD3BC, Batch

D = obs_dim(get_layout("room"))


def make_agent(config: TrainConfig, seed: int = 0, fit: bool = True) -> TD3BC:
    """An agent with seeded weights and (optionally) a non-trivial normaliser."""
    torch.manual_seed(seed)
    agent = TD3BC(D, config)
    if fit:
        rng = np.random.default_rng(seed)
        agent.normalizer.fit(rng.normal(3.0, 2.0, (500, D)).astype(np.float32))
    return agent


def clone(agent: TD3BC) -> TD3BC:
    """A second agent in exactly the same state, through a saved state dict (as a checkpoint).

    (Loading ``agent.state_dict()`` directly would share the Adam moment tensors between the
    two optimisers: torch's ``Optimizer.load_state_dict`` does not copy same-device tensors.)
    """
    buf = io.BytesIO()
    torch.save(agent.state_dict(), buf)
    buf.seek(0)
    twin = TD3BC(D, agent.config)
    twin.load_state_dict(torch.load(buf, weights_only=False))
    return twin


def raw_obs(n: int, seed: int = 1) -> torch.Tensor:
    return torch.as_tensor(np.random.default_rng(seed).normal(3.0, 2.0, (n, D)),
                           dtype=torch.float32)


def hand_batch(agent: TD3BC, n_demo: int, n_exp: int, exp_action: str = "opposite",
               seed: int = 2) -> Batch:
    """Demo rows with in-range actions, experience rows with actions far from the actor's."""
    g = torch.Generator().manual_seed(seed)
    n = n_demo + n_exp
    obs = raw_obs(n, seed)
    with torch.no_grad():
        pi = agent.actor(agent.normalizer(obs))
    action = torch.rand((n, 2), generator=g) * 2 - 1
    if exp_action == "opposite":  # as far from pi(s) as the action box allows
        action[n_demo:] = -torch.sign(pi[n_demo:])
    elif exp_action == "same-side":
        action[n_demo:] = torch.sign(pi[n_demo:])
    else:
        raise ValueError(exp_action)
    reward = torch.zeros(n)
    reward[:n_demo:5] = 5.0
    return Batch(obs=obs, action=action, reward=reward, next_obs=raw_obs(n, seed + 100),
                 not_done=torch.ones(n), n_demo=n_demo)


def expected_bc(agent: TD3BC, batch: Batch) -> tuple[float, float]:
    """(mean over the demo rows, mean over all rows) of ||pi(s) - a||^2, before any update."""
    with torch.no_grad():
        pi = agent.actor(agent.normalizer(batch.obs))
    sq = ((pi - batch.action) ** 2).sum(dim=-1)
    return float(sq[: batch.n_demo].mean()), float(sq.mean())


def noise_for(batch: Batch) -> torch.Tensor:
    return torch.randn((len(batch.obs), 2), generator=torch.Generator().manual_seed(3))


# -- shapes -----------------------------------------------------------------------------------
@pytest.mark.parametrize("b", [1, 7, 128])
def test_actor_output_shape_and_range(tiny_config, b):
    agent = make_agent(tiny_config())
    x = torch.randn(b, D) * 100.0  # far outside the normalised range: tanh must still bound it
    u = agent.actor(x)
    assert u.shape == (b, 2)
    assert torch.all(u >= -1.0) and torch.all(u <= 1.0)


@pytest.mark.parametrize("b", [1, 9])
def test_critic_returns_both_q_values(tiny_config, b):
    agent = make_agent(tiny_config())
    obs_n, a = torch.randn(b, D), torch.rand(b, 2) * 2 - 1
    q = agent.critic(obs_n, a)
    assert q.shape == (2, b)
    assert not torch.allclose(q[0], q[1])  # two independently initialised critics
    torch.testing.assert_close(agent.critic.q1(obs_n, a), q[0], atol=1e-6, rtol=1e-6)


@pytest.mark.parametrize("v_min", [0.0, 0.1])
def test_scale_maps_the_actor_box_onto_the_action_bounds(tiny_config, v_min):
    agent = make_agent(tiny_config(v_min=v_min), fit=False)
    corners = np.array([[-1.0, -1.0], [1.0, 1.0], [0.0, 0.0], [-1.0, 1.0]])
    np.testing.assert_allclose(agent.scale(corners),
                               [[v_min, -1.0], [0.25, 1.0], [(v_min + 0.25) / 2, 0.0],
                                [v_min, 1.0]], atol=1e-12)
    u = np.random.default_rng(0).uniform(-1, 1, (1000, 2))
    a = agent.scale(u)
    assert a.shape == (1000, 2)
    assert np.all((a[:, 0] >= v_min) & (a[:, 0] <= 0.25))  # within v in [0, 0.25]
    assert np.all((a[:, 1] >= -1.0) & (a[:, 1] <= 1.0))
    # a torch tensor is accepted too
    np.testing.assert_allclose(agent.scale(torch.as_tensor(u, dtype=torch.float32)), a,
                               atol=1e-7)


@pytest.mark.parametrize("v_min", [0.0, 0.1])
def test_scale_and_unscale_are_inverses(tiny_config, v_min):
    agent = make_agent(tiny_config(v_min=v_min), fit=False)
    rng = np.random.default_rng(1)
    u = rng.uniform(-1, 1, (500, 2))
    np.testing.assert_allclose(agent.unscale(agent.scale(u)), u, atol=1e-12)
    a = np.column_stack([rng.uniform(v_min, 0.25, 500), rng.uniform(-1.0, 1.0, 500)])
    np.testing.assert_allclose(agent.scale(agent.unscale(a)), a, atol=1e-12)
    np.testing.assert_allclose(agent.unscale([[v_min, -1.0], [0.25, 1.0]]), [[-1, -1], [1, 1]])


def test_unscale_clips_out_of_range_actions(tiny_config):
    agent = make_agent(tiny_config(), fit=False)
    np.testing.assert_allclose(agent.unscale([[0.5, 3.0], [-0.1, -2.0]]), [[1, 1], [-1, -1]])


@pytest.mark.parametrize("n", [1, 13])
def test_act_on_raw_observations(tiny_config, n):
    agent = make_agent(tiny_config())
    obs = raw_obs(n).numpy()
    u = agent.act(obs)
    assert isinstance(u, np.ndarray) and u.shape == (n, 2)
    assert np.all(np.abs(u) <= 1.0)
    # act normalises: the actor on (obs - mean) / std
    mean, std = agent.normalizer.mean.numpy(), agent.normalizer.std.numpy()
    assert not np.allclose(mean, 0.0) and not np.allclose(std, 1.0)
    with torch.no_grad():
        manual = agent.actor(torch.as_tensor((obs - mean) / std)).numpy()
    np.testing.assert_allclose(u, manual, atol=1e-6)
    np.testing.assert_array_equal(agent.act(obs), u)  # deterministic


# -- the behavioural-cloning term ---------------------------------------------------------------
def test_bc_loss_is_the_mean_over_the_demo_rows_only(tiny_config):
    agent = make_agent(tiny_config(policy_delay=1))
    batch = hand_batch(agent, n_demo=8, n_exp=24)
    demo_only, all_rows = expected_bc(agent, batch)
    assert all_rows > demo_only + 0.5  # the experience rows would dominate a whole-batch mean
    out = agent.update(batch, noise_for(batch))
    assert float(out["bc_loss"]) == pytest.approx(demo_only, rel=1e-5, abs=1e-7)


def test_experience_actions_do_not_change_the_bc_loss(tiny_config):
    agent = make_agent(tiny_config(policy_delay=1))
    twin = clone(agent)
    a = hand_batch(agent, n_demo=8, n_exp=24, exp_action="opposite")
    b = hand_batch(agent, n_demo=8, n_exp=24, exp_action="same-side")
    torch.testing.assert_close(a.action[:8], b.action[:8], rtol=0, atol=0)
    assert not torch.equal(a.action[8:], b.action[8:])
    bc_a = float(agent.update(a, noise_for(a))["bc_loss"])
    bc_b = float(twin.update(b, noise_for(b))["bc_loss"])
    assert bc_a == pytest.approx(bc_b, rel=1e-6, abs=1e-8)


def test_without_the_rl_term_the_actor_ignores_the_experience_rows(tiny_config):
    """lambda_RL = 0: the actor's step is the BC gradient alone, which sees only demo rows."""
    agent = make_agent(tiny_config(policy_delay=1, lambda_rl=0.0))
    twin = clone(agent)
    a = hand_batch(agent, n_demo=8, n_exp=24, exp_action="opposite")
    b = hand_batch(agent, n_demo=8, n_exp=24, exp_action="same-side")
    b = b._replace(reward=b.reward.clone().index_fill_(0, torch.arange(8, 32), -5.0))
    agent.update(a, noise_for(a))
    twin.update(b, noise_for(b))
    for p, q in zip(agent.actor.parameters(), twin.actor.parameters(), strict=True):
        assert torch.equal(p, q)
    # ... while the critics, trained on the whole batch, did see the difference
    assert any(not torch.equal(p, q) for p, q in
               zip(agent.critic.parameters(), twin.critic.parameters(), strict=True))


def test_actor_steps_only_every_policy_delay_updates(tiny_config):
    agent = make_agent(tiny_config())  # policy_delay 2
    batch = hand_batch(agent, n_demo=8, n_exp=8)
    before = [p.clone() for p in agent.actor.parameters()]
    first = agent.update(batch, noise_for(batch))
    assert "bc_loss" not in first and "actor_loss" not in first
    assert {"critic_loss", "q_mean"} <= set(first)
    assert all(torch.equal(p, q) for p, q in zip(before, agent.actor.parameters(), strict=True))
    demo_only, _ = expected_bc(agent, batch)
    second = agent.update(batch, noise_for(batch))
    assert {"critic_loss", "q_mean", "actor_loss", "bc_loss"} <= set(second)
    assert float(second["bc_loss"]) == pytest.approx(demo_only, rel=1e-5, abs=1e-7)
    assert any(not torch.equal(p, q) for p, q in zip(before, agent.actor.parameters(),
                                                       strict=True))
    assert agent.updates == 2
    assert all(np.isfinite(float(v)) for v in second.values())


def test_state_dict_round_trip(tiny_config):
    agent = make_agent(tiny_config(policy_delay=1))
    batch = hand_batch(agent, n_demo=8, n_exp=8)
    for _ in range(3):
        agent.update(batch, noise_for(batch))
    agent.set_schedule(10**6)
    twin = clone(agent)
    obs = raw_obs(5).numpy()
    np.testing.assert_array_equal(twin.act(obs), agent.act(obs))
    assert twin.updates == 3
    assert (twin.lambda_rl, twin.lambda_bc) == (agent.lambda_rl, agent.lambda_bc)
    # the two continue identically
    out_a, out_b = agent.update(batch, noise_for(batch)), twin.update(batch, noise_for(batch))
    assert float(out_a["bc_loss"]) == float(out_b["bc_loss"])
    for p, q in zip(agent.actor.parameters(), twin.actor.parameters(), strict=True):
        assert torch.equal(p, q)


# -- schedule ---------------------------------------------------------------------------------
def test_lambdas_and_actor_lr_switch_exactly_at_their_epochs():
    c = TrainConfig(lambda_switch_epoch=3, lr_drop_epoch=5)
    assert [c.lambdas(e) for e in range(7)] == [(10 / 3, 20 / 3)] * 3 + [(5.0, 5.0)] * 4
    assert [c.actor_lr_at(e) for e in range(7)] == [1e-4] * 5 + [1e-5] * 2
    paper = PRESETS["paper"]
    assert paper.lambdas(349) == (10 / 3, 20 / 3) and paper.lambdas(350) == (5.0, 5.0)
    assert paper.actor_lr_at(649) == 1e-4 and paper.actor_lr_at(650) == 1e-5


def test_set_schedule_sets_the_optimiser_lr_and_the_lambdas(tiny_config):
    c = tiny_config(lambda_switch_epoch=2, lr_drop_epoch=4)
    agent = make_agent(c, fit=False)
    critic_lrs = [g["lr"] for g in agent.critic_opt.param_groups]
    assert (agent.lambda_rl, agent.lambda_bc) == c.lambdas(0)
    for epoch in [0, 1, 2, 3, 4, 5, 100, 3]:
        agent.set_schedule(epoch)
        assert (agent.lambda_rl, agent.lambda_bc) == c.lambdas(epoch)
        assert [g["lr"] for g in agent.actor_opt.param_groups] == \
            [c.actor_lr_at(epoch)] * len(agent.actor_opt.param_groups)
        assert [g["lr"] for g in agent.critic_opt.param_groups] == critic_lrs
    agent.set_schedule(1)
    assert (agent.lambda_rl, agent.lambda_bc) == (10 / 3, 20 / 3)
    assert agent.actor_opt.param_groups[0]["lr"] == 1e-4
    agent.set_schedule(4)
    assert (agent.lambda_rl, agent.lambda_bc) == (5.0, 5.0)
    assert agent.actor_opt.param_groups[0]["lr"] == 1e-5
    assert agent.critic_opt.param_groups[0]["lr"] == 8e-4


def test_paper_preset_has_the_papers_numbers():
    p = preset("paper")
    assert p == PRESETS["paper"] == TrainConfig()
    assert p.prefill_steps == 50_000
    assert p.epochs == 800 and p.steps_per_epoch == 5000
    assert p.update_every == 5 and p.updates_per_epoch == 1000
    assert p.epochs * p.updates_per_epoch == 800_000
    assert p.eval_episodes == 10
    assert p.lambda_switch_epoch == 350 and p.lr_drop_epoch == 650
    assert p.p_env == 0.25
    assert p.lambda_rl == pytest.approx(10 / 3) and p.lambda_bc == pytest.approx(20 / 3)
    assert p.lambda_rl_late == 5.0 and p.lambda_bc_late == 5.0
    assert p.actor_lr == 1e-4 and p.actor_lr_late == 1e-5
    assert p.critic_lr == 8e-4
    assert p.gamma == 0.99 and p.tau == 0.005
    assert p.expl_noise == 0.2 and p.policy_noise == 0.05
    assert p.policy_delay == 2
    assert p.batch_demo == 64 and p.batch_exp == 64
    assert p.buffer_size == 1_000_000
    assert p.hidden == (256, 256, 256)


def test_fast_preset_keeps_the_algorithm_and_the_switch_fractions():
    fast, paper = preset("fast"), preset("paper")
    assert fast.lambda_switch_epoch == round(fast.epochs * 350 / 800)
    assert fast.lr_drop_epoch == round(fast.epochs * 650 / 800)
    assert 0 < fast.lambda_switch_epoch < fast.lr_drop_epoch < fast.epochs
    assert fast.epochs < paper.epochs and fast.prefill_steps < paper.prefill_steps
    schedule = {"prefill_steps", "epochs", "steps_per_epoch", "lambda_switch_epoch",
                "lr_drop_epoch", "checkpoint_every"}
    for f in fields(TrainConfig):
        if f.name not in schedule:
            assert getattr(fast, f.name) == getattr(paper, f.name), f.name


def test_unknown_preset_is_rejected():
    with pytest.raises(ValueError, match="turbo"):
        preset("turbo")


def test_with_overrides_rejects_unknown_names_listing_them():
    with pytest.raises(ValueError) as err:
        TrainConfig().with_overrides({"nosuch": 1, "epochs": 3, "alsobad": "x"})
    assert "nosuch" in str(err.value) and "alsobad" in str(err.value)
    assert "epochs, " not in str(err.value).split(";")[0]  # only the unknown ones are named
    with pytest.raises(ValueError, match="nosuch"):
        preset("fast", {"nosuch": 1})


def test_with_overrides_coerces_cli_strings():
    base = TrainConfig()
    c = base.with_overrides({"epochs": "7", "actor_lr": "3e-4", "gamma": "1",
                             "timeout_is_terminal": "false", "hidden": ["16", "8"],
                             "seed": "5", "device": "cpu", "p_env": "0.5"})
    assert c.epochs == 7 and type(c.epochs) is int
    assert c.actor_lr == 3e-4 and type(c.actor_lr) is float
    assert c.gamma == 1.0 and type(c.gamma) is float
    assert c.timeout_is_terminal is False
    assert c.hidden == (16, 8) and all(type(h) is int for h in c.hidden)
    assert c.seed == 5 and c.p_env == 0.5 and c.device == "cpu"
    assert base.epochs == 800  # the original is unchanged
    for text, value in [("1", True), ("true", True), ("Yes", True), ("on", True), ("0", False),
                        ("no", False), ("OFF", False), (True, True), (False, False)]:
        assert base.with_overrides({"timeout_is_terminal": text}).timeout_is_terminal is value
    with pytest.raises(ValueError, match="timeout_is_terminal"):
        base.with_overrides({"timeout_is_terminal": "maybe"})
    with pytest.raises(ValueError, match="epochs"):
        base.with_overrides({"epochs": "0"})  # still validated


def test_config_round_trips_through_json(tmp_path):
    c = preset("fast", {"hidden": [32, 32], "seed": 3, "timeout_is_terminal": False})
    assert TrainConfig.from_dict(c.to_dict()) == c
    c.save(tmp_path / "config.json")
    assert TrainConfig.from_dict(json.loads((tmp_path / "config.json").read_text())) == c


def test_scalar_hidden_override_is_not_split_into_digits():
    try:
        hidden = TrainConfig().with_overrides({"hidden": "256"}).hidden
    except ValueError:
        return  # rejecting it is fine too
    assert hidden == (256,)


def test_bad_override_value_names_the_field():
    with pytest.raises(ValueError, match="epochs"):
        TrainConfig().with_overrides({"epochs": "abc"})
