"""The training loop, once for E runs: pre-fill, interact, update, evaluate, log, checkpoint.

The algorithm's gradient step lives in the learner (:mod:`trainer.learner`); this module only
schedules it. One epoch = ``steps_per_epoch`` interactions of ``num_envs`` batched robots per
run, one update per ``update_every`` interactions, then ``eval_episodes`` deterministic
evaluation episodes per run.

A single training is E = 1: ``Trainer(config, demos, out_dir, callback)``. A study trains E
policies of one layout together, ``Trainer(config, [RunSpec(...), ...])``: every update is one
:meth:`trainer.stacked.StackedTD3BC.update` for all of them, while each run keeps its own
env, buffers and random streams (:mod:`trainer.run`), so a run trained with others follows
the sample path it would follow alone (docs/decisions/one-loop-for-e-runs.md). What the runs
share: the update count and the schedule.
"""

from __future__ import annotations

import logging
import random
import time
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch

from demos.demoset import DemoSet
from sim.layout import get_layout
from sim.sensing import obs_dim
from trainer.buffers import stack_batches
from trainer.config import TrainConfig
from trainer.learner import Learner, make_learner
from trainer.precision import resolve as resolve_precision
from trainer.run import (
    CHECKPOINT,
    METRICS_CSV,
    EpochMetrics,
    ProgressCallback,
    Run,
    RunSpec,
    buffer_rows,
)

__all__ = ["CHECKPOINT", "METRICS_CSV", "EpochMetrics", "ProgressCallback", "RunSpec",
           "TrainResult", "Trainer", "buffer_rows", "seed_everything"]


log = logging.getLogger("navstudy.trainer")
PHASES = ("start", "interaction", "sample", "update", "evaluation", "after_epoch")


@dataclass(frozen=True)
class TrainResult:
    status: str  # "finished" or "cancelled"
    learner: Learner
    runs: list[Run]

    @property
    def metrics(self) -> list[EpochMetrics]:
        """The first run's epochs (a single training's only run)."""
        return self.runs[0].history

    @property
    def out_dir(self) -> Path | None:
        return self.runs[0].out_dir


def seed_everything(seed: int) -> None:
    """Seed python's, numpy's and torch's global generators."""
    random.seed(seed)
    np.random.seed(seed % 2**32)
    torch.manual_seed(seed)


class Trainer:
    """Trains E policies of one layout with one learner; one policy is E = 1."""

    def __init__(self, config: TrainConfig, demos: DemoSet | Sequence[RunSpec],
                 out_dir: str | Path | None = None,
                 callback: ProgressCallback | None = None) -> None:
        """``demos``: one run's demo set (seeded by ``config.seed``, its files in ``out_dir``,
        its epochs told to ``callback``), or the runs to train together, each with its own
        name, demos, seed, directory and callback."""
        if isinstance(demos, DemoSet):
            specs = [RunSpec("", demos, config.seed, out_dir, callback)]
        elif out_dir is not None or callback is not None:
            raise ValueError("runs trained together carry their own directory and callback")
        else:
            specs = list(demos)
        _check_together(config, specs)
        if config.threads > 0:  # before the precision probe, which times this thread count
            torch.set_num_threads(config.threads)
        layout = get_layout(specs[0].demos.layout)
        # precision=auto becomes fp32 or bf16 here, before anything is built or saved, so
        # every run's config, checkpoint and policy name the precision trained in
        config, self.precision_note = resolve_precision(
            config, obs_dim(layout), len(specs),
            checkpoints=[Path(s.out_dir) / CHECKPOINT for s in specs if s.out_dir is not None])
        if self.precision_note.startswith("precision auto"):
            log.info("%s", self.precision_note)
        self.config = config
        seed_everything(specs[0].seed)
        self.layout = layout
        self.obs_dim = obs_dim(self.layout)
        for spec in specs:
            have = spec.demos.transitions.obs.shape[1]
            if have != self.obs_dim:
                raise ValueError(f"demo observations have size {have}, layout "
                                 f"{self.layout.name!r} needs {self.obs_dim}")
        self.learner = make_learner(self.obs_dim, config, [s.seed for s in specs])
        self.runs = [Run(spec, config, self.layout, self.learner, e)
                     for e, spec in enumerate(specs)]
        # wall seconds per phase of the whole training (``navstudy bench train --end-to-end``):
        # start (pre-fill or resume), interaction, sample, update, evaluation, after_epoch
        # (metrics file, callback, checkpoint); timing only, it changes no result
        self.phases: dict[str, float] = dict.fromkeys(PHASES, 0.0)

    @property
    def epoch(self) -> int:
        """Finished epochs (every run has finished as many)."""
        return self.runs[0].epoch

    def start(self, resume: bool = True) -> None:
        """Load each run's checkpoint when resuming; pre-fill the runs that have none."""
        t0 = time.perf_counter()
        self._start(resume)
        self.phases["start"] += time.perf_counter() - t0

    def _start(self, resume: bool) -> None:
        for run in self.runs:
            if resume and run.out_dir is not None and (run.out_dir / CHECKPOINT).exists():
                run.load_checkpoint(run.out_dir / CHECKPOINT)
            if run.obs is None:
                run.prefill()
        epochs = {run.epoch for run in self.runs}
        if len(epochs) != 1:
            raise ValueError("the runs' checkpoints are at different epochs "
                             f"({sorted(epochs)}); resume them alone or start over")

    def run_epoch(self) -> list[EpochMetrics]:
        """One epoch of every run; each run's metrics."""
        c, learner, runs = self.config, self.learner, self.runs
        learner.set_schedule(self.epoch)
        t0 = time.perf_counter()
        sums: dict[str, torch.Tensor] = {}
        counts: dict[str, int] = {}
        updates_due = 0
        clock, phases = time.perf_counter, self.phases
        for _ in range(c.steps_per_epoch // c.num_envs):
            t = clock()
            for run in runs:
                run.step(run.explore())
            phases["interaction"] += clock() - t
            updates_due += c.num_envs
            while updates_due >= c.update_every:
                updates_due -= c.update_every
                t = clock()
                parts = [run.sample() for run in runs]
                if len(parts) == 1:
                    batch, noise = parts[0]
                else:
                    batch = stack_batches([b for b, _ in parts])
                    noise = torch.stack([n for _, n in parts])
                t1 = clock()
                phases["sample"] += t1 - t
                for key, value in learner.update(batch, noise).items():
                    sums[key] = sums.get(key, 0.0) + value
                    counts[key] = counts.get(key, 0) + 1
                phases["update"] += clock() - t1
        # one host sync per epoch
        t = clock()
        means = {k: [x / counts[k] for x in v.reshape(-1).tolist()] for k, v in sums.items()}
        phases["update"] += clock() - t  # the sync waits for the last queued update
        seconds = time.perf_counter() - t0
        t = clock()
        out = [run.close_epoch({k: v[e] for k, v in means.items()}, seconds)
               for e, run in enumerate(runs)]
        phases["evaluation"] += clock() - t
        return out

    def train(self, resume: bool = True) -> TrainResult:
        """Run (or continue) every run to ``config.epochs``; returns when finished or
        cancelled (any run's callback returning False stops all, each checkpointed)."""
        self.start(resume)
        while self.epoch < self.config.epochs:
            metrics = self.run_epoch()
            t = time.perf_counter()
            going = [run.after_epoch(m) for run, m in zip(self.runs, metrics, strict=True)]
            self.phases["after_epoch"] += time.perf_counter() - t
            if not all(going):
                for run, g in zip(self.runs, going, strict=True):
                    if g:  # the others wrote theirs in after_epoch
                        run.save_checkpoint()
                return TrainResult("cancelled", self.learner, self.runs)
        return TrainResult("finished", self.learner, self.runs)


def _check_together(config: TrainConfig, specs: list[RunSpec]) -> None:
    if not specs:
        raise ValueError("no runs to train")
    names = [s.name for s in specs]
    if len(set(names)) != len(names):
        raise ValueError(f"run names must be unique, got {names}")
    layouts = {s.demos.layout for s in specs}
    if len(layouts) != 1:
        raise ValueError("runs trained together share one layout (one observation size); got "
                         f"{sorted(layouts)}")
    if len(specs) > 1 and config.learner != "fast":
        raise ValueError("training several runs together needs learner=fast")
