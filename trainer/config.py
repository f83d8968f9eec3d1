"""Training configuration: every hyper-parameter in one dataclass, with presets.

``paper`` is the seed paper's schedule ("Training"): 5e4 random pre-fill steps, 800 epochs of
5000 interactions with one update every 5 (800 k updates), 10 evaluation episodes per epoch,
lambda switch at epoch 350, actor learning-rate drop at epoch 650.

``fast`` scales the schedule down for quick studies on a laptop-class CPU: the same algorithm
and numbers, with fewer pre-fill steps and epochs of fewer interactions, and the two switch
epochs moved to the same fractions of the run (350/800 and 650/800). Updates per interaction
(1 per 5) are kept, so the ratio of learning to experience is the paper's.
"""

from __future__ import annotations

import json
from dataclasses import asdict, dataclass, fields, replace
from pathlib import Path
from typing import Any


@dataclass(frozen=True)
class TrainConfig:
    """TD3 + demonstrations (seed paper, "Reinforcement Learning from Demonstrations")."""

    # networks and optimisation
    hidden: tuple[int, ...] = (256, 256, 256)  # actor and both critics, 3 x 256
    actor_lr: float = 1e-4  # actor learning rate
    actor_lr_late: float = 1e-5  # actor learning rate from lr_drop_epoch on
    lr_drop_epoch: int = 650  # epoch at which the actor lr drops
    critic_lr: float = 8e-4  # critic learning rate
    gamma: float = 0.99  # discount
    tau: float = 0.005  # soft target update rate
    policy_delay: int = 2  # actor and targets update every 2nd critic update
    expl_noise: float = 0.2  # std of Gaussian exploration noise (actor space [-1, 1])
    policy_noise: float = 0.05  # std of target policy smoothing noise (actor space)
    noise_clip: float = 0.1  # (decision) clip of the target smoothing noise, 2 x its std
    # (decision) slowest speed the policy commands: the demonstrations' own lower bound
    # (participants choose 0.10-0.25 m/s). The env accepts v >= 0, but a policy that may stop
    # learns to freeze wherever it is unsure (standing still never collides); one that acts in
    # the demonstrated speed range cannot.
    v_min: float = 0.10
    # behavioural cloning (Nair et al. style: BC only on the demo half of each batch)
    lambda_rl: float = 10 / 3  # weight of the RL objective J before the switch
    lambda_bc: float = 20 / 3  # weight of the BC loss before the switch
    lambda_rl_late: float = 5.0  # weight of J from lambda_switch_epoch on
    lambda_bc_late: float = 5.0  # weight of the BC loss from lambda_switch_epoch on
    lambda_switch_epoch: int = 350  # epoch at which both lambdas become 5
    # data
    batch_demo: int = 64  # demo transitions per update
    batch_exp: int = 64  # experience transitions per update
    buffer_size: int = 1_000_000  # experience buffer B_E
    # schedule
    prefill_steps: int = 50_000  # random-action steps before learning
    epochs: int = 800  # training epochs
    steps_per_epoch: int = 5000  # environment interactions per epoch
    update_every: int = 5  # one update per this many interactions
    eval_episodes: int = 10  # deterministic evaluation episodes per epoch
    num_envs: int = 10  # (decision) robots stepped together; 10 -> 2 updates per env step
    checkpoint_every: int = 10  # epochs between checkpoints (and at the end)
    # environment
    p_env: float = 0.25  # probability of placing an episode around a scenario
    timeout_is_terminal: bool = True  # (decision) the paper ends episodes at a time-out
    # run
    seed: int = 0  # seeds python, numpy and torch
    device: str = "cpu"  # torch device ("cuda" where one exists)
    # torch intra-op threads; 0 = torch's default (every core). (decision, measured by
    # `navstudy bench train`) A lone training is fastest with every core; trainings side by
    # side (queue workers, train-many) use one thread per process, one process per core.
    threads: int = 0
    # learner: "fast" (trainer.stacked: stacked agents, hand-written gradients) or "reference"
    # (trainer.td3bc: autograd); the same algorithm, checkpoints interchangeable
    engine: str = "fast"
    # matmul precision of the fast learner: "fp32", or "bf16" (matmuls in bfloat16, fp32
    # master weights, optimiser and losses); the reference learner is fp32 only
    precision: str = "fp32"

    def __post_init__(self) -> None:
        positive = ("actor_lr", "critic_lr", "batch_demo", "batch_exp", "buffer_size",
                    "epochs", "steps_per_epoch", "update_every", "num_envs", "policy_delay",
                    "checkpoint_every")
        for name in positive:
            if getattr(self, name) <= 0:
                raise ValueError(f"{name} must be positive, got {getattr(self, name)}")
        if not 0.0 < self.gamma <= 1.0 or not 0.0 < self.tau <= 1.0:
            raise ValueError("gamma and tau must lie in (0, 1]")
        if not 0.0 <= self.p_env <= 1.0:
            raise ValueError(f"p_env must lie in [0, 1], got {self.p_env}")
        if self.prefill_steps < self.batch_exp:
            raise ValueError(f"prefill_steps ({self.prefill_steps}) must be at least batch_exp "
                             f"({self.batch_exp})")
        if self.engine not in ("fast", "reference"):
            raise ValueError(f"engine must be 'fast' or 'reference', got {self.engine!r}")
        if self.precision not in ("fp32", "bf16"):
            raise ValueError(f"precision must be 'fp32' or 'bf16', got {self.precision!r}")
        if self.engine == "reference" and self.precision != "fp32":
            raise ValueError("the reference engine runs in fp32 only; use engine=fast for bf16")
        if self.steps_per_epoch % self.num_envs:
            raise ValueError(f"steps_per_epoch ({self.steps_per_epoch}) must be a multiple of "
                             f"num_envs ({self.num_envs})")

    # -- schedule ------------------------------------------------------------------------
    def lambdas(self, epoch: int) -> tuple[float, float]:
        """(lambda_RL, lambda_BC) in force during ``epoch`` (0-based)."""
        if epoch >= self.lambda_switch_epoch:
            return self.lambda_rl_late, self.lambda_bc_late
        return self.lambda_rl, self.lambda_bc

    def actor_lr_at(self, epoch: int) -> float:
        return self.actor_lr_late if epoch >= self.lr_drop_epoch else self.actor_lr

    @property
    def updates_per_epoch(self) -> int:
        return self.steps_per_epoch // self.update_every

    # -- (de)serialisation ---------------------------------------------------------------
    def to_dict(self) -> dict[str, Any]:
        return asdict(self)

    def with_overrides(self, overrides: dict[str, Any]) -> TrainConfig:
        """A copy with fields replaced; unknown names raise ``ValueError`` naming them."""
        known = {f.name: f for f in fields(self)}
        unknown = sorted(set(overrides) - set(known))
        if unknown:
            raise ValueError(f"unknown training config field(s): {', '.join(unknown)}; known: "
                             f"{', '.join(sorted(known))}")
        clean = {name: _coerce(name, getattr(self, name), value)
                 for name, value in overrides.items()}
        return replace(self, **clean)

    def resume_compatible(self, other: TrainConfig) -> list[str]:
        """Fields that differ from ``other`` and would make a resumed run a different run."""
        free = {"epochs", "checkpoint_every", "threads", "device", "engine"}
        return [f.name for f in fields(self)
                if f.name not in free and getattr(self, f.name) != getattr(other, f.name)]

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> TrainConfig:
        return cls().with_overrides(data)

    def save(self, path: str | Path) -> None:
        Path(path).write_text(json.dumps(self.to_dict(), indent=2) + "\n")


def _coerce(name: str, current: Any, value: Any) -> Any:
    """Convert an override (possibly a CLI string) to the field's type, or say what is wrong."""
    if name == "hidden":
        if isinstance(value, str):
            value = [v for v in value.replace("[", "").replace("]", "").split(",") if v.strip()]
        elif isinstance(value, int | float):
            value = [value]
        try:
            sizes = tuple(_as_int(name, v) for v in value)
        except TypeError:
            raise ValueError(f"hidden must be a list of layer sizes, got {value!r}") from None
        if not sizes or min(sizes) < 1:
            raise ValueError(f"hidden must be a list of positive layer sizes, got {value!r}")
        return sizes
    if isinstance(current, bool):
        return _as_bool(name, value)
    if isinstance(current, int):
        return _as_int(name, value)
    if isinstance(current, float):
        try:
            return float(value)
        except (TypeError, ValueError):
            raise ValueError(f"{name} must be a number, got {value!r}") from None
    if isinstance(current, str):
        return str(value)
    return value


def _as_int(name: str, value: Any) -> int:
    try:
        f = float(value)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be an integer, got {value!r}") from None
    if not f.is_integer():
        raise ValueError(f"{name} must be an integer, got {value!r}")
    return int(f)


def _as_bool(name: str, value: Any) -> bool:
    if isinstance(value, bool):
        return value
    text = str(value).strip().lower()
    if text in ("1", "true", "yes", "on"):
        return True
    if text in ("0", "false", "no", "off"):
        return False
    raise ValueError(f"{name} must be true or false, got {value!r}")


def _fast() -> TrainConfig:
    # 60 epochs of 2500 interactions = 30 k updates after a 5 k-step pre-fill; switch epochs at
    # the paper's fractions of the run.
    epochs = 60
    return TrainConfig(prefill_steps=5_000, epochs=epochs, steps_per_epoch=2500,
                       lambda_switch_epoch=round(epochs * 350 / 800),
                       lr_drop_epoch=round(epochs * 650 / 800), checkpoint_every=5)


PRESETS: dict[str, TrainConfig] = {"paper": TrainConfig(), "fast": _fast()}


def preset(name: str, overrides: dict[str, Any] | None = None) -> TrainConfig:
    """A preset by name with optional field overrides."""
    if name not in PRESETS:
        raise ValueError(f"unknown preset {name!r}; available: {', '.join(PRESETS)}")
    return PRESETS[name].with_overrides(overrides or {})
