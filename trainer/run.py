"""One training run: a policy's demonstrations, env, buffers, random streams, counters and files.

:class:`trainer.loop.Trainer` drives E runs with one learner. Each run keeps everything that
makes it the run it is, so its sample path is the same whether it is trained alone or with
others: its env (placements), its exploration noise (numpy), its minibatch indices and target
noise (a torch generator), its pre-fill. Its checkpoint (``checkpoint.pt``, one ``torch.save``
dict: the learner's state for this run, buffer, env state, counters, history, config and every
RNG state) and ``metrics.csv`` are the single-run formats, so a resumed run continues exactly
as an uninterrupted one would, alone or in a group.
"""

from __future__ import annotations

import csv
import random
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass, replace
from pathlib import Path

import numpy as np
import torch

from demos.demoset import DemoSet
from sim.env import BatchNavEnv
from sim.files import atomic_write
from sim.layout import Layout
from sim.placement import Placement, Placer, scenario_placement
from sim.rollout import Rollouts, rollout
from trainer.buffers import Batch, DemoBuffer, ReplayBuffer, merged_batch
from trainer.config import TrainConfig
from trainer.learner import Learner
from trainer.rundir import RunFile

CHECKPOINT = RunFile.CHECKPOINT
METRICS_CSV = RunFile.METRICS
FORMAT, VERSION = "navstudy-checkpoint", 2  # version 1 named the learner's state "agent"


@dataclass(frozen=True)
class EpochMetrics:
    """What one epoch reports to the progress callback and to metrics.csv."""

    epoch: int  # 1-based count of finished epochs
    epochs: int
    env_steps: int
    updates: int
    eval_return: float
    eval_length: float
    success_rate: float
    collision_rate: float
    timeout_rate: float
    bc_loss: float
    critic_loss: float
    actor_loss: float
    q_mean: float
    lambda_rl: float
    lambda_bc: float
    actor_lr: float
    elapsed_s: float

    def to_dict(self) -> dict:
        return asdict(self)


# The callback receives each epoch's metrics; returning False cancels the run (a checkpoint is
# written first, so a cancelled run can be resumed). Runs trained together stop together.
ProgressCallback = Callable[[EpochMetrics], bool | None]
# Told the path of each checkpoint the run has just written (a queue worker copies it into the
# database there, so that another machine can resume the run).
CheckpointCallback = Callable[[Path], None]


@dataclass(frozen=True)
class RunSpec:
    """One policy to train: a name, its demonstrations and seed, where its files go (None:
    nowhere) and who hears of its epochs."""

    name: str
    demos: DemoSet
    seed: int
    out_dir: Path | None = None
    callback: ProgressCallback | None = None
    on_checkpoint: CheckpointCallback | None = None


def demo_anchors(layout: Layout, demos: DemoSet) -> Placement:
    """The demonstration configuration the anchor branch of training is placed around (seed
    paper, "Training"): per demonstration its executed start pose and its goal (the end of
    its commands, the moved goal), with its scenario's human."""
    executed = demos.executed()
    human = scenario_placement(layout, [d.stroke.scenario for d in executed]).human
    return Placement(np.stack([d.path[0] for d in executed]), human,
                     np.stack([d.goal for d in executed]))


def buffer_rows(config: TrainConfig) -> int:
    """Experience rows a run needs: never more than it can fill (the fast preset needs far
    fewer than 1e6); a resumed run with more epochs grows the buffer
    (ReplayBuffer.load_state_dict)."""
    return min(config.buffer_size, config.prefill_steps + config.epochs * config.steps_per_epoch)


class Run:
    """Run ``index`` of ``learner`` (see the module docstring)."""

    def __init__(self, spec: RunSpec, config: TrainConfig, layout: Layout, learner: Learner,
                 index: int) -> None:
        self.name, self.demos, self.callback = spec.name, spec.demos, spec.callback
        self.on_checkpoint = spec.on_checkpoint
        self.out_dir = Path(spec.out_dir) if spec.out_dir is not None else None
        self.config = config if config.seed == spec.seed else replace(config, seed=spec.seed)
        self.layout, self.learner, self.index = layout, learner, index
        seed, device = self.config.seed, learner.device
        self.env = BatchNavEnv(layout, config.num_envs, seed=seed, config=config.env)
        # config.placement: the anchor branch around these demos, or the layout's scenarios
        self.anchors = demo_anchors(layout, spec.demos) if config.placement == "demos" else None
        if self.anchors is not None:  # before the env's first reset draws a placement
            self.env.world.placer = Placer(layout, config.env, self.anchors)
        t = spec.demos.transitions
        # actions enter the buffers in actor space
        self.demo_buffer = DemoBuffer(t._replace(action=learner.unscale(t.action)), device)
        self.buffer = ReplayBuffer(buffer_rows(config), learner.obs_dim, device)
        self.np_rng = np.random.default_rng([seed, 1])  # exploration actions
        self.gen = torch.Generator(device=device).manual_seed(seed)  # sampling, target noise
        self.epoch = 0
        self.env_steps = 0
        self.history: list[EpochMetrics] = []
        self.obs: np.ndarray | None = None
        self.elapsed = 0.0

    # -- interaction ---------------------------------------------------------------------
    def step(self, action_u: np.ndarray) -> None:
        """Step the env with actor-space actions and store the transitions."""
        obs = self.obs
        next_obs, reward, term, trunc, info = self.env.step(self.learner.scale(action_u))
        done = term | (trunc & self.config.timeout_is_terminal)
        self.buffer.add(obs, action_u, reward, info["final_obs"], done)
        self.obs = next_obs
        self.env_steps += len(obs)

    def prefill(self) -> None:
        """Random actions for ``prefill_steps``, then fit the observation normaliser."""
        c = self.config
        self.obs, _ = self.env.reset(seed=c.seed)
        for _ in range(-(-c.prefill_steps // c.num_envs)):
            self.step(self.np_rng.uniform(-1.0, 1.0, (c.num_envs, 2)))
        stats = np.concatenate([self.demos.transitions.obs,
                                self.buffer.obs[: self.buffer.size].cpu().numpy()])
        self.learner.fit_normalizer(stats, self.index)

    def explore(self) -> np.ndarray:
        """Exploration actions: the policy's plus Gaussian noise, clipped to the actor box."""
        u = self.learner.act(self.obs, self.index)
        noise = self.np_rng.normal(0.0, self.config.expl_noise, u.shape)
        return np.clip(u + noise, -1.0, 1.0)

    def sample(self) -> tuple[Batch, torch.Tensor]:
        """This run's merged batch and its target-smoothing noise, from its own generator."""
        c = self.config
        batch = merged_batch(self.demo_buffer, self.buffer, c.batch_demo, c.batch_exp, self.gen)
        noise = torch.randn((c.batch_demo + c.batch_exp, 2), generator=self.gen,
                            device=self.gen.device)
        return batch, noise

    def policy(self, obs: np.ndarray) -> np.ndarray:
        """Deterministic physical actions (v, omega) for raw observations."""
        return self.learner.scale(self.learner.act(obs, self.index))

    # -- epochs --------------------------------------------------------------------------
    def evaluate(self) -> Rollouts:
        """Deterministic episodes from training placements (own seed per epoch: resumable)."""
        placer = Placer(self.layout, self.config.env, self.anchors)
        rng = np.random.default_rng([self.config.seed, 2, self.epoch])
        placement = placer.training(rng, self.config.eval_episodes)
        return rollout(self.layout, self.policy, placement, config=self.config.env)

    def close_epoch(self, mean: dict[str, float], seconds: float) -> EpochMetrics:
        """Evaluate, count the epoch and record its metrics (``mean``: mean update losses,
        ``seconds``: the epoch's interaction and update time)."""
        c, learner = self.config, self.learner
        t0 = time.perf_counter()
        ev = self.evaluate()
        self.epoch += 1
        self.elapsed += seconds + time.perf_counter() - t0
        nan = float("nan")
        m = EpochMetrics(
            epoch=self.epoch, epochs=c.epochs, env_steps=self.env_steps,
            updates=learner.updates, eval_return=float(ev.returns.mean()),
            eval_length=float(ev.lengths.mean()), success_rate=ev.rate("success"),
            collision_rate=ev.rate("collision"), timeout_rate=ev.rate("timeout"),
            bc_loss=mean.get("bc_loss", nan), critic_loss=mean.get("critic_loss", nan),
            actor_loss=mean.get("actor_loss", nan), q_mean=mean.get("q_mean", nan),
            lambda_rl=learner.lambda_rl, lambda_bc=learner.lambda_bc,
            actor_lr=c.actor_lr_at(self.epoch - 1), elapsed_s=self.elapsed)
        self.history.append(m)
        return m

    def after_epoch(self, m: EpochMetrics) -> bool:
        """Write metrics, tell the callback, checkpoint when due; False: cancel."""
        self.write_metrics()
        last = self.epoch == self.config.epochs
        keep_going = self.callback(m) if self.callback else True
        if last or self.epoch % self.config.checkpoint_every == 0 or keep_going is False:
            self.save_checkpoint()
        return keep_going is not False

    # -- checkpoints ---------------------------------------------------------------------
    def state_dict(self) -> dict:
        return {"format": FORMAT, "version": VERSION, "config": self.config.to_dict(),
                "layout": self.layout.name, "learner": self.learner.state_dict(self.index),
                "buffer": self.buffer.state_dict(), "env": self.env.state_dict(),
                "obs": self.obs, "epoch": self.epoch, "env_steps": self.env_steps,
                "elapsed": self.elapsed, "history": [m.to_dict() for m in self.history],
                "rng": {"numpy": self.np_rng.bit_generator.state,
                        "torch_gen": self.gen.get_state(),
                        "torch_global": torch.get_rng_state(), "python": random.getstate()}}

    def load_state_dict(self, state: dict) -> None:
        if state.get("format") != FORMAT or state.get("version", 1) not in (1, VERSION):
            raise ValueError("not a navstudy checkpoint")
        if state["layout"] != self.layout.name:
            raise ValueError(f"checkpoint is for layout {state['layout']!r}, not "
                             f"{self.layout.name!r}")
        saved = TrainConfig.from_dict(state["config"])
        differ = self.config.resume_differences(saved)
        if differ:
            raise ValueError("the checkpoint was trained with other settings ("
                             + ", ".join(f"{k}={v!r}" for k, v in differ.items())
                             + "); use the same settings to resume, or start over")
        self.learner.load_state_dict(state["learner" if "learner" in state else "agent"],
                                     self.index)
        self.buffer.load_state_dict(state["buffer"])
        self.env.load_state_dict(state["env"])
        self.obs = state["obs"]
        self.epoch, self.env_steps = int(state["epoch"]), int(state["env_steps"])
        self.elapsed = float(state["elapsed"])
        self.history = [EpochMetrics(**m) for m in state["history"]]
        rng = state["rng"]
        self.np_rng.bit_generator.state = rng["numpy"]
        self.gen.set_state(rng["torch_gen"])
        torch.set_rng_state(rng["torch_global"])
        random.setstate(rng["python"])

    def save_checkpoint(self, path: str | Path | None = None) -> Path | None:
        """Write the checkpoint atomically (temporary file, then rename); the run's own
        checkpoint (``path`` None) is then told to ``on_checkpoint``."""
        own = path is None
        if own:
            if self.out_dir is None:
                return None
            path = self.out_dir / CHECKPOINT
        path = Path(path)
        with atomic_write(path) as f:
            torch.save(self.state_dict(), f)
        if own and self.on_checkpoint is not None:
            self.on_checkpoint(path)
        return path

    def load_checkpoint(self, path: str | Path) -> None:
        self.load_state_dict(torch.load(path, map_location=self.learner.device,
                                        weights_only=False))

    def write_metrics(self) -> None:
        if self.out_dir is None:
            return
        with atomic_write(self.out_dir / METRICS_CSV, "w", newline="") as f:
            writer = csv.DictWriter(f, fieldnames=list(EpochMetrics.__dataclass_fields__))
            writer.writeheader()
            writer.writerows(m.to_dict() for m in self.history)
