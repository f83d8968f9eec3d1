"""Replay buffers (trainer.buffers): the packed row layout is the field-by-field buffer exactly."""

from __future__ import annotations

import numpy as np
import torch

from demos.transitions import Transitions
from trainer.buffers import FIELDS, DemoBuffer, ReplayBuffer, merged_batch

D = 7


def transitions(n: int, seed: int) -> dict[str, np.ndarray]:
    rng = np.random.default_rng(seed)
    return {"obs": rng.normal(size=(n, D)), "action": rng.uniform(-1, 1, (n, 2)),
            "reward": rng.normal(size=n), "next_obs": rng.normal(size=(n, D)),
            "terminated": rng.random(n) < 0.3}


def test_add_writes_each_field_as_float32_into_the_ring():
    buf = ReplayBuffer(25, D, torch.device("cpu"))
    chunks = [transitions(10, s) for s in range(3)]  # 30 rows: the ring wraps after 25
    for t in chunks:
        buf.add(t["obs"], t["action"], t["reward"], t["next_obs"], t["terminated"])
    assert buf.size == 25 and buf.ptr == 5
    flat = {k: np.concatenate([t[k] for t in chunks]) for k in chunks[0]}
    order = np.r_[25:30, 5:25]  # rows 0-4 hold transitions 25-29
    f32 = lambda a: torch.as_tensor(a, dtype=torch.float32)  # noqa: E731
    assert torch.equal(buf.obs, f32(flat["obs"][order]))
    assert torch.equal(buf.action, f32(flat["action"][order]))
    assert torch.equal(buf.reward, f32(flat["reward"][order]))
    assert torch.equal(buf.next_obs, f32(flat["next_obs"][order]))
    assert torch.equal(buf.not_done, 1.0 - f32(flat["terminated"][order]))


def test_merged_batch_is_the_per_field_gather_of_the_same_draws():
    t = transitions(40, 1)
    demo = DemoBuffer(Transitions(obs=t["obs"], action=t["action"], reward=t["reward"],
                                  next_obs=t["next_obs"], terminated=t["terminated"]),
                      torch.device("cpu"))
    exp = ReplayBuffer(100, D, torch.device("cpu"))
    e = transitions(60, 2)
    exp.add(e["obs"], e["action"], e["reward"], e["next_obs"], e["terminated"])
    batch = merged_batch(demo, exp, 16, 24, torch.Generator().manual_seed(5))
    gen = torch.Generator().manual_seed(5)
    d_idx, e_idx = torch.randint(0, 40, (16,), generator=gen), torch.randint(0, 60, (24,),
                                                                            generator=gen)
    for name, got in zip(FIELDS, batch[:5], strict=True):
        want = torch.cat([getattr(demo, name)[d_idx], getattr(exp, name)[e_idx]])
        assert got.is_contiguous() and torch.equal(got, want), name
    assert batch.n_demo == 16 and batch.obs.shape == (40, D) and batch.reward.shape == (40,)


def test_state_dict_holds_each_field_of_the_filled_rows():
    buf = ReplayBuffer(50, D, torch.device("cpu"))
    t = transitions(20, 3)
    buf.add(t["obs"], t["action"], t["reward"], t["next_obs"], t["terminated"])
    state = buf.state_dict()
    assert {k: tuple(state[k].shape) for k in FIELDS} == {
        "obs": (20, D), "action": (20, 2), "reward": (20,), "next_obs": (20, D),
        "not_done": (20,)}
    again = ReplayBuffer(50, D, torch.device("cpu"))
    again.load_state_dict(state)
    assert torch.equal(again.data, buf.data) and again.ptr == buf.ptr == 20
