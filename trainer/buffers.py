"""Replay buffers: a run's experience (ring buffer) and its fixed demonstration buffer.

Both hold tensors on the device they are given, preallocated. Actions enter already in actor
space [-1, 1] (the caller scales them, as SB3's buffers expect): a buffer knows nothing of the
learner. Sampling draws indices from a seeded ``torch.Generator``, so a run is reproducible and
resumable (the generator state is checkpointed).
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
import torch

from demos.transitions import Transitions

FIELDS = ("obs", "action", "reward", "next_obs", "not_done")


class Batch(NamedTuple):
    """A merged batch: the first ``n_demo`` rows are demonstrations. Actions in [-1, 1].

    One run's batch is ``(B, ...)``; the batch of E runs updated together is ``(E, B, ...)``.
    """

    obs: torch.Tensor
    action: torch.Tensor
    reward: torch.Tensor
    next_obs: torch.Tensor
    not_done: torch.Tensor  # 1 - terminated
    n_demo: int


class _Store:
    """Transitions as rows of one packed ``(capacity, 2 D + 4)`` tensor: obs, action, reward,
    next_obs, not_done side by side. The fields are column views of it (the buffer's API), and
    a minibatch is one row gather instead of one per field (``navstudy bench train
    --end-to-end``: sampling took ~2.5 % of a fast training's wall time with five)."""

    def __init__(self, capacity: int, obs_dim: int, device: torch.device) -> None:
        self.capacity = int(capacity)
        self.device = device
        self.data = torch.zeros((self.capacity, 2 * obs_dim + 4), dtype=torch.float32,
                                device=device)
        self._columns = _columns(obs_dim)
        self.obs, self.action, self.reward, self.next_obs, self.not_done = _fields(
            self.data, self._columns)
        self.size = 0

    def take(self, idx: torch.Tensor) -> torch.Tensor:
        """The packed rows ``idx`` (split them with :func:`_fields`)."""
        return self.data[idx]

    def state_dict(self) -> dict:
        # clones: a slice would make torch.save write all capacity rows
        n = self.size
        return {k: getattr(self, k)[:n].cpu().clone() for k in FIELDS} | {"size": n}

    def load_state_dict(self, state: dict) -> None:
        n = self.size = int(state["size"])
        for key in FIELDS:
            getattr(self, key)[:n] = state[key].to(self.device)


def _columns(obs_dim: int) -> list[slice | int]:
    d = obs_dim
    return [slice(0, d), slice(d, d + 2), d + 2, slice(d + 3, 2 * d + 3), 2 * d + 3]


def _fields(rows: torch.Tensor, columns: list[slice | int]) -> list[torch.Tensor]:
    """The five field views of packed rows ``(..., 2 D + 4)``."""
    return [rows[..., c] for c in columns]


class ReplayBuffer(_Store):
    """Ring buffer of the run's own transitions (B_E)."""

    def __init__(self, capacity: int, obs_dim: int, device: torch.device) -> None:
        super().__init__(capacity, obs_dim, device)
        self.ptr = 0

    def add(self, obs: np.ndarray, action_u: np.ndarray, reward: np.ndarray,
            next_obs: np.ndarray, terminated: np.ndarray) -> None:
        """Append ``n`` transitions (actions in actor space)."""
        n = len(obs)
        idx = (self.ptr + np.arange(n)) % self.capacity
        # one packed block (float32 as each field's own tensor would round it), one write
        rows = np.empty((n, self.data.shape[1]), dtype=np.float32)
        (o, a, r, no, nd) = _fields(rows, self._columns)
        o[:], a[:], r[:], no[:] = obs, action_u, reward, next_obs
        nd[:] = 1.0 - np.asarray(terminated, dtype=np.float32)
        self.data[torch.as_tensor(idx, device=self.device)] = torch.from_numpy(rows).to(
            self.device)
        self.ptr = int((self.ptr + n) % self.capacity)
        self.size = min(self.size + n, self.capacity)

    def state_dict(self) -> dict:
        # keep the ring order so the resumed buffer overwrites the same rows
        return {**super().state_dict(), "ptr": self.ptr, "capacity": self.capacity}

    def load_state_dict(self, state: dict) -> None:
        if int(state.get("capacity", self.capacity)) == self.capacity:
            super().load_state_dict(state)
            self.ptr = int(state["ptr"])
            return
        # Another capacity (a resumed run with more epochs): keep the newest rows, oldest first.
        ptr, n = int(state["ptr"]), int(state["size"])
        order = torch.cat([torch.arange(ptr, n), torch.arange(0, ptr)]) if n else torch.arange(0)
        keep = order[-self.capacity:]
        chrono = {k: state[k][keep] for k in FIELDS}
        super().load_state_dict({**chrono, "size": len(keep)})
        self.ptr = len(keep) % self.capacity


class DemoBuffer(_Store):
    """All demonstration transitions, loaded once and never changed.

    ``demos.action`` must already be in actor space (see :meth:`TD3BC.unscale`).
    """

    def __init__(self, demos: Transitions, device: torch.device) -> None:
        super().__init__(demos.size, demos.obs.shape[1], device)
        t = lambda a: torch.as_tensor(np.asarray(a), dtype=torch.float32)  # noqa: E731
        self.obs[:] = t(demos.obs).to(device)
        self.next_obs[:] = t(demos.next_obs).to(device)
        self.action[:] = t(demos.action).to(device)
        self.reward[:] = t(demos.reward).to(device)
        self.not_done[:] = 1.0 - t(demos.terminated).to(device)
        self.size = demos.size


def merged_batch(demo: DemoBuffer, exp: ReplayBuffer, n_demo: int, n_exp: int,
                 gen: torch.Generator) -> Batch:
    """64 demo + 64 experience transitions (by default), demo rows first."""
    d = torch.randint(0, demo.size, (n_demo,), generator=gen, device=gen.device)
    e = torch.randint(0, exp.size, (n_exp,), generator=gen, device=gen.device)
    rows = torch.cat([demo.take(d), exp.take(e)])
    # contiguous fields: what the learner's batched matmuls read
    return Batch(*(f.contiguous() for f in _fields(rows, demo._columns)), n_demo=n_demo)


def stack_batches(batches: list[Batch]) -> Batch:
    """E runs' ``(B, ...)`` batches as one ``(E, B, ...)`` batch (same ``n_demo``)."""
    return Batch(*(torch.stack(parts) for parts in zip(*(b[:5] for b in batches), strict=True)),
                 n_demo=batches[0].n_demo)
