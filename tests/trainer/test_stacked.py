"""The fast stacked learner against the reference autograd learner (the oracle)."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from trainer.config import TrainConfig
from trainer.stacked import StackedTD3BC
from trainer.td3bc import TD3BC, Batch

D = 14
CFG = TrainConfig(hidden=(48, 48, 48))


def references(n: int, config: TrainConfig = CFG) -> list[TD3BC]:
    rng = np.random.default_rng(0)
    agents = []
    for seed in range(n):
        torch.manual_seed(seed)
        agent = TD3BC(D, config)
        agent.normalizer.fit(rng.normal(1.0, 2.0, (300, D)).astype(np.float32))
        agents.append(agent)
    return agents


def batches(n_agents: int, steps: int, seed: int = 1):
    g = torch.Generator().manual_seed(seed)
    n = 128
    for _ in range(steps):
        yield [(Batch(torch.randn(n, D, generator=g), torch.rand(n, 2, generator=g) * 2 - 1,
                      torch.randn(n, generator=g), torch.randn(n, D, generator=g),
                      (torch.rand(n, generator=g) > 0.1).float(), 64),
                torch.randn(n, 2, generator=g)) for _ in range(n_agents)]


def stack(per_agent) -> tuple[Batch, torch.Tensor]:
    bs = [b for b, _ in per_agent]
    return (Batch(*[torch.stack([b[i] for b in bs]) for i in range(5)], n_demo=bs[0].n_demo),
            torch.stack([nz for _, nz in per_agent]))


def assert_states_close(a: dict, b: dict, atol: float) -> None:
    for part in ("normalizer", "actor", "critic", "actor_target", "critic_target"):
        assert a[part].keys() == b[part].keys()
        for name in a[part]:
            assert a[part][name].shape == b[part][name].shape, (part, name)
            torch.testing.assert_close(a[part][name], b[part][name], atol=atol, rtol=0)
    for opt in ("actor_opt", "critic_opt"):
        assert a[opt]["state"].keys() == b[opt]["state"].keys()
        for i, st in a[opt]["state"].items():
            assert float(st["step"]) == float(b[opt]["state"][i]["step"])
            for k in ("exp_avg", "exp_avg_sq"):
                torch.testing.assert_close(st[k], b[opt]["state"][i][k], atol=atol, rtol=0)
    assert a["updates"] == b["updates"]


def test_three_stacked_agents_follow_three_reference_agents():
    refs = references(3)
    fast = StackedTD3BC(D, CFG, agents=3)
    for e, r in enumerate(refs):
        fast.load_agent_state_dict(e, r.state_dict())
    for per_agent in batches(3, 7):  # 7 critic steps, 3 actor steps with Polyak
        expected = [r.update(b, nz) for r, (b, nz) in zip(refs, per_agent, strict=True)]
        got = fast.update(*stack(per_agent))
        assert set(got) == set(expected[-1]) | set(expected[0])
        for key, values in got.items():
            assert values.shape == (3,)
            want = [float(x[key]) for x in expected]
            np.testing.assert_allclose(values.numpy(), want, rtol=1e-5, atol=1e-6)
    for e, r in enumerate(refs):
        assert_states_close(fast.agent_state_dict(e), r.state_dict(), atol=1e-6)
        obs = np.random.default_rng(e).normal(size=(9, D)).astype(np.float32)
        np.testing.assert_allclose(fast.act_agent(e, obs), r.act(obs), atol=1e-6)


def test_agent_state_round_trips_through_the_reference_format():
    fast = StackedTD3BC(D, CFG, agents=2, seeds=[3, 4])
    fast.fit_normalizer(np.random.default_rng(1).normal(0, 3, (100, D)), e=1)
    for per_agent in batches(2, 4):
        fast.update(*stack(per_agent))
    ref = TD3BC(D, CFG)
    ref.load_state_dict(fast.agent_state_dict(1))
    obs = np.random.default_rng(2).normal(size=(5, D)).astype(np.float32)
    np.testing.assert_allclose(ref.act(obs), fast.act_agent(1, obs), atol=1e-6)
    again = StackedTD3BC(D, CFG, agents=2)
    again.load_agent_state_dict(0, fast.agent_state_dict(0))
    again.load_agent_state_dict(1, ref.state_dict())
    for e in (0, 1):
        assert_states_close(again.agent_state_dict(e), fast.agent_state_dict(e), atol=0)


def test_agents_do_not_influence_each_other():
    a = StackedTD3BC(D, CFG, agents=2, seeds=[0, 1])
    b = StackedTD3BC(D, CFG, agents=2, seeds=[0, 1])
    for per_agent, other in zip(batches(2, 4, seed=1), batches(2, 4, seed=9), strict=True):
        a.update(*stack(per_agent))
        b.update(*stack([per_agent[0], other[1]]))  # agent 1 sees other data
    assert_states_close(a.agent_state_dict(0), b.agent_state_dict(0), atol=0)
    with pytest.raises(AssertionError):
        assert_states_close(a.agent_state_dict(1), b.agent_state_dict(1), atol=1e-3)


def test_each_agent_starts_from_its_own_seed():
    together = StackedTD3BC(D, CFG, agents=3, seeds=[5, 6, 7])
    alone = StackedTD3BC(D, CFG, agents=1, seeds=[6])
    assert_states_close(together.agent_state_dict(1), alone.agent_state_dict(0), atol=0)
    assert not torch.equal(together.agent_state_dict(0)["actor"]["net.0.weight"],
                           together.agent_state_dict(1)["actor"]["net.0.weight"])
    w = alone.agent_state_dict(0)["critic"]["weights.1"]
    assert w.abs().max() <= 1 / np.sqrt(48) and w.std() > 0.5 / np.sqrt(3 * 48)  # nn.Linear


def test_bf16_step_is_close_to_the_fp32_step():
    """bf16 only changes rounding: one update moves the weights the same way."""
    fp32 = StackedTD3BC(D, CFG, agents=2)
    bf16 = StackedTD3BC(D, TrainConfig(hidden=(48, 48, 48), precision="bf16"), agents=2)
    before = fp32.agent_state_dict(0)["critic"]["weights.1"].clone()
    for e in (0, 1):
        bf16.load_agent_state_dict(e, fp32.agent_state_dict(e))
    per_agent = next(batches(2, 1))
    out32, out16 = fp32.update(*stack(per_agent)), bf16.update(*stack(per_agent))
    np.testing.assert_allclose(out16["critic_loss"], out32["critic_loss"], rtol=0.02)
    d32 = fp32.agent_state_dict(0)["critic"]["weights.1"] - before
    d16 = bf16.agent_state_dict(0)["critic"]["weights.1"] - before
    cos = float((d32 * d16).sum() / (d32.norm() * d16.norm()))
    assert cos > 0.9
    assert not torch.equal(d32, d16)  # the bf16 path really ran in bf16


def test_bad_settings_are_refused():
    with pytest.raises(ValueError, match="precision"):
        TrainConfig(precision="fp16")
    with pytest.raises(ValueError, match="engine"):
        TrainConfig(engine="jax")
    with pytest.raises(ValueError, match="reference engine runs in fp32"):
        TrainConfig(engine="reference", precision="bf16")
    with pytest.raises(ValueError, match="3 agents need 3 seeds"):
        StackedTD3BC(D, CFG, agents=3, seeds=[1, 2])


@pytest.mark.skipif(not torch.cuda.is_available(), reason="needs a CUDA device")
@pytest.mark.parametrize("precision", ["fp32", "bf16"])
def test_the_same_code_runs_on_cuda(precision):
    cfg = TrainConfig(hidden=(48, 48, 48), device="cuda", precision=precision)
    fast = StackedTD3BC(D, cfg, agents=2)
    cpu = StackedTD3BC(D, TrainConfig(hidden=(48, 48, 48), precision=precision), agents=2)
    for e in (0, 1):
        cpu.load_agent_state_dict(e, {k: v for k, v in fast.agent_state_dict(e).items()})
    for per_agent in batches(2, 4):
        batch, noise = stack(per_agent)
        on_gpu = Batch(*(t.cuda() for t in batch[:5]), n_demo=batch.n_demo)
        got, want = fast.update(on_gpu, noise.cuda()), cpu.update(batch, noise)
        np.testing.assert_allclose(got["critic_loss"].cpu().numpy(),
                                   want["critic_loss"].numpy(), rtol=0.05)


@pytest.mark.filterwarnings("ignore:`torch.jit.script_method` is deprecated:DeprecationWarning")
def test_compiled_kernels_compute_the_same_update():
    eager = StackedTD3BC(D, CFG, agents=2, seeds=[0, 1])
    compiled = StackedTD3BC(D, CFG, agents=2, seeds=[0, 1])
    compiled.compile()
    for per_agent in batches(2, 2):  # a critic-only and a critic + actor update
        want, got = eager.update(*stack(per_agent)), compiled.update(*stack(per_agent))
        for key in want:
            np.testing.assert_allclose(got[key].numpy(), want[key].numpy(), rtol=1e-5)
    for e in (0, 1):
        assert_states_close(compiled.agent_state_dict(e), eager.agent_state_dict(e), atol=1e-6)
