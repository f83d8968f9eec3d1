"""``precision=auto``: bf16 only where the hardware has it and a start-up probe finds it faster.

The fast learner's bf16 (hidden layers in bfloat16, fp32 ends and master weights;
docs/decisions/bf16-precision.md) pays only on hardware with native bf16 arithmetic. Without
it, bf16 matmuls are emulated and slower: one machine of this project's kind with AVX-512F but
no AMX or AVX512-BF16 ran bf16 matmuls at 32 GFLOP/s against fp32's 106 (``bench train``: bf16
at 0.4x fp32); one with AMX ran them at 460-930 against 206.

:func:`resolve` turns ``auto`` into ``fp32`` or ``bf16`` for one training, with the reason:

1. a run directory whose checkpoint was trained in some precision keeps it (a resumed run goes
   on as it began, whichever machine resumes it);
2. the reference learner is fp32 only;
3. bf16 needs native support: on CUDA ``torch.cuda.is_bf16_supported()``, on a CPU the
   ``amx_bf16`` or ``avx512_bf16`` flag in ``/proc/cpuinfo`` (no readable flags: none);
4. then a probe (well under a second) times the learner's own update, at the training's
   network sizes and group size, in both precisions: bf16 is picked only when it is at least
   :data:`MARGIN` faster.

The trainer logs the choice (logger ``navstudy.trainer``) and trains with the resolved config,
so ``config.json``, the checkpoint and the policy record name ``fp32`` or ``bf16``, never
``auto``. No preset defaults to ``auto``: golden and reproducibility runs stay fp32.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import replace
from pathlib import Path

import torch

from trainer.config import TrainConfig

NATIVE_FLAGS = ("amx_bf16", "avx512_bf16")  # /proc/cpuinfo flags of native bf16 arithmetic
MARGIN = 0.9  # (decision) bf16 must take at most 90 % of fp32's update time: noise never flips it
PROBE_BUDGET_S = 0.12  # per precision, after one warm-up update
PROBE_MAX_UPDATES = 8

Probe = Callable[[TrainConfig, int, int], tuple[float, float]]


def cpu_flags(cpuinfo: str | Path = "/proc/cpuinfo") -> set[str]:
    """The CPU's feature flags (the first ``flags`` line); empty where none can be read."""
    try:
        text = Path(cpuinfo).read_text()
    except OSError:
        return set()
    for line in text.splitlines():
        if line.startswith("flags"):
            return set(line.split(":", 1)[1].split())
    return set()


def native_bf16(device: str, flags: set[str] | None = None) -> tuple[bool, str]:
    """Whether ``device`` has native bf16 arithmetic, and what says so."""
    dev = torch.device(device)
    if dev.type == "cuda":
        ok = torch.cuda.is_available() and torch.cuda.is_bf16_supported()
        return ok, f"CUDA bf16 {'supported' if ok else 'not supported'}"
    if dev.type != "cpu":
        return False, f"no bf16 check for device type {dev.type!r}"
    flags = cpu_flags() if flags is None else flags
    have = [f for f in NATIVE_FLAGS if f in flags]
    if have:
        return True, f"CPU flags {', '.join(have)}"
    return False, f"CPU without {' or '.join(NATIVE_FLAGS)}"


def probe_update(config: TrainConfig, obs_dim: int, runs: int) -> tuple[float, float]:
    """Seconds per learner update in fp32 and in bf16 (the fastest of a few each), on
    random data; torch's global random state is left as it was."""
    from trainer.buffers import Batch
    from trainer.stacked import StackedTD3BC

    b, dev = config.batch_demo + config.batch_exp, torch.device(config.device)
    seconds = []
    with torch.random.fork_rng(devices=[]):
        gen = torch.Generator(device=dev).manual_seed(0)
        rand = lambda *s: torch.rand(s, generator=gen, device=dev)  # noqa: E731
        batch = Batch(rand(runs, b, obs_dim), rand(runs, b, 2) * 2 - 1, rand(runs, b),
                      rand(runs, b, obs_dim), torch.ones(runs, b, device=dev),
                      n_demo=config.batch_demo)
        noise = torch.randn((runs, b, 2), generator=gen, device=dev)
        for precision in ("fp32", "bf16"):
            learner = StackedTD3BC(obs_dim, replace(config, precision=precision,
                                                    learner="fast"), runs=runs)
            learner.update(batch, noise)  # warm-up: first-call allocations
            times, start = [], time.perf_counter()
            while len(times) < 2 or (len(times) < PROBE_MAX_UPDATES
                                     and time.perf_counter() - start < PROBE_BUDGET_S):
                t = time.perf_counter()
                learner.update(batch, noise)
                if dev.type == "cuda":
                    torch.cuda.synchronize(dev)
                times.append(time.perf_counter() - t)
            seconds.append(min(times))
    return seconds[0], seconds[1]


def saved_precision(checkpoints: list[Path]) -> str | None:
    """The precision the first existing checkpoint was trained in (None: none exists)."""
    for path in checkpoints:
        if path.exists():
            state = torch.load(path, map_location="cpu", weights_only=False, mmap=True)
            return state.get("config", {}).get("precision", "fp32")
    return None


def resolve(config: TrainConfig, obs_dim: int, runs: int = 1, *,
            checkpoints: list[Path] = (), flags: set[str] | None = None,
            probe: Probe | None = None) -> tuple[TrainConfig, str]:
    """``config`` with ``precision`` resolved (see the module docstring), and why."""
    if config.precision != "auto":
        return config, f"precision {config.precision} (set)"

    def pick(precision: str, why: str) -> tuple[TrainConfig, str]:
        return replace(config, precision=precision), f"precision auto -> {precision}: {why}"

    saved = saved_precision(list(checkpoints))
    if saved is not None:
        return pick(saved, "the run's checkpoint was trained in it")
    if config.learner != "fast":
        return pick("fp32", "the reference learner is fp32 only")
    native, why = native_bf16(config.device, flags)
    if not native:
        return pick("fp32", f"no native bf16 ({why})")
    fp32_s, bf16_s = (probe or probe_update)(config, obs_dim, runs)
    speed = f"update {bf16_s * 1e3:.1f} ms in bf16 vs {fp32_s * 1e3:.1f} ms in fp32"
    if bf16_s <= MARGIN * fp32_s:
        return pick("bf16", f"{why}; {speed}")
    return pick("fp32", f"{why}, but bf16 is not faster here ({speed})")
