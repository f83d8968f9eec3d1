"""Training configuration: every hyper-parameter in one dataclass, with presets.

``paper`` is the seed paper's schedule ("Training"): 5e4 random pre-fill steps, 800 epochs of
5000 interactions with one update every 5 (800 k updates), 10 evaluation episodes per epoch,
lambda switch at epoch 350, actor learning-rate drop at epoch 650.

``paper`` also has the actor loss as the paper writes it (Eq. 3 and 4: ``actor_q="min"``,
``bc_reduction="sum"``) and places episodes around the demonstrations (``placement="demos"``);
``fast`` keeps the variants trained before (Q1, BC mean, around the scenarios) until they are
measured at its schedule (docs/decisions/learner-equations.md).

``fast`` scales the schedule down for quick studies on a laptop-class CPU: the same
numbers, with fewer pre-fill steps and epochs of fewer interactions, and the two switch
epochs moved to the same fractions of the run (350/800 and 650/800). Updates per interaction
(1 per 5) are kept, so the ratio of learning to experience is the paper's.
"""

from __future__ import annotations

import json
import warnings
from dataclasses import asdict, dataclass, fields, replace
from functools import cache
from pathlib import Path
from typing import Any, Literal, get_args, get_origin, get_type_hints

from pydantic import ConfigDict, TypeAdapter, ValidationError, create_model

from demos.processing import SPEED_MIN
from sim.config import NavConfig
from sim.files import atomic_write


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
    # (participants choose SPEED_MIN..SPEED_MAX). The env accepts v >= 0, but a policy that may stop
    # learns to freeze wherever it is unsure (standing still never collides); one that acts in
    # the demonstrated speed range cannot.
    v_min: float = SPEED_MIN
    # behavioural cloning (Nair et al. style: BC only on the demo half of each batch)
    lambda_rl: float = 10 / 3  # weight of the RL objective J before the switch
    lambda_bc: float = 20 / 3  # weight of the BC loss before the switch
    lambda_rl_late: float = 5.0  # weight of J from lambda_switch_epoch on
    lambda_bc_late: float = 5.0  # weight of the BC loss from lambda_switch_epoch on
    lambda_switch_epoch: int = 350  # epoch at which both lambdas become 5
    # the actor loss's two variants (docs/decisions/learner-equations.md). "sum": the BC loss
    # summed over the b_D demo rows, as Eq. 4 writes it; "mean": averaged over them (b_D
    # times weaker against the RL term at the same lambda_BC)
    bc_reduction: Literal["sum", "mean"] = "sum"
    # "min": the actor's RL term J through min(Q1, Q2), as Eq. 3 writes it; "q1": through Q1
    # (TD3's choice). Either way the critic target uses the *target* actor pi' (TD3, and the
    # paper's own phi*): Eq. 1's online pi reads as a typo and is not an option
    actor_q: Literal["min", "q1"] = "min"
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
    # environment: the task's numbers (rewards, time-out, placement), all recorded in
    # config.json; training and its evaluation episodes use them. Training placement has two
    # branches: env.p_env (0.25, the paper's table) is the share of the *random* branch (robot,
    # human, goal at random), 1 - p_env that of the *anchor* branch, "around the demonstration
    # configuration" (docs/decisions/p-env-branch.md)
    env: NavConfig = NavConfig()
    # what the anchor branch is placed around: "demos", the participant's own demonstrations
    # (each one's executed start pose and its moved goal, with its scenario's human), as the
    # paper writes it; "scenario": the layout scenarios' fixed starts and goals (trained before)
    placement: Literal["demos", "scenario"] = "demos"
    timeout_is_terminal: bool = True  # (decision) the paper ends episodes at a time-out
    # run
    seed: int = 0  # seeds python, numpy and torch
    device: str = "cpu"  # torch device ("cuda" where one exists)
    # torch intra-op threads; 0 = torch's default (every core). (decision, measured by
    # `navstudy bench train`) A lone training is fastest with every core; trainings side by
    # side (queue workers, train-many) use one thread per process, one process per core.
    threads: int = 0
    # "fast" (trainer.stacked: runs stacked, hand-written gradients) or "reference"
    # (trainer.td3bc: autograd); the same algorithm, checkpoints interchangeable
    learner: Literal["fast", "reference"] = "fast"
    # matmul precision of the fast learner: "fp32", or "bf16" (matmuls in bfloat16, fp32
    # master weights, optimiser and losses; docs/decisions/bf16-precision.md); the reference
    # learner is fp32 only; "auto": bf16 where the hardware has native bf16 and a start-up
    # probe finds it faster, else fp32 (trainer.precision; the trainer records the resolved
    # one). (decision) fp32 stays the default, batched groups included: bf16 has not been
    # validated on every persona x layout at this preset
    precision: Literal["fp32", "bf16", "auto"] = "fp32"

    def __post_init__(self) -> None:
        positive = ("actor_lr", "critic_lr", "batch_demo", "batch_exp", "buffer_size",
                    "epochs", "steps_per_epoch", "update_every", "num_envs", "policy_delay",
                    "checkpoint_every")
        for name in positive:
            if getattr(self, name) <= 0:
                raise ValueError(f"{name} must be positive, got {getattr(self, name)}")
        if not self.hidden or min(self.hidden) < 1:
            raise ValueError(f"hidden must be a list of positive layer sizes, got "
                             f"{list(self.hidden)}")
        if not 0.0 < self.gamma <= 1.0 or not 0.0 < self.tau <= 1.0:
            raise ValueError("gamma and tau must lie in (0, 1]")
        if not isinstance(self.env, NavConfig):
            raise ValueError(f"env must be a NavConfig, got {type(self.env).__name__}")
        if self.env.demo_goal_reward:
            raise ValueError("env.demo_goal_reward must be false: the goal reward is paid on "
                             "demonstration transitions only")
        if self.prefill_steps < self.batch_exp:
            raise ValueError(f"prefill_steps ({self.prefill_steps}) must be at least batch_exp "
                             f"({self.batch_exp})")
        if self.learner not in ("fast", "reference"):
            raise ValueError(f"learner must be 'fast' or 'reference', got {self.learner!r}")
        if self.precision not in ("fp32", "bf16", "auto"):
            raise ValueError(f"precision must be 'fp32', 'bf16' or 'auto', got "
                             f"{self.precision!r}")
        if self.bc_reduction not in ("sum", "mean"):
            raise ValueError(f"bc_reduction must be 'sum' or 'mean', got {self.bc_reduction!r}")
        if self.actor_q not in ("min", "q1"):
            raise ValueError(f"actor_q must be 'min' or 'q1', got {self.actor_q!r}")
        if self.placement not in ("demos", "scenario"):
            raise ValueError(f"placement must be 'demos' or 'scenario', got {self.placement!r}")
        if self.learner == "reference" and self.precision == "bf16":
            raise ValueError("the reference learner runs in fp32 only; use learner=fast for "
                             "bf16")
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

    def with_overrides(self, overrides: dict[str, Any], *, text: bool = False) -> TrainConfig:
        """A copy with fields replaced, validated with pydantic.

        ``env`` takes a partial dict, merged into the current env config; ``"env.p_env"``
        names one of its fields. Values must have their field's JSON type exactly (no numbers
        as strings, no booleans as integers, no NaN or infinity), except with ``text``, where
        string values were typed by a person (``--set epochs=3``, ``hidden=32,32,32``,
        ``timeout_is_terminal=yes``) and are parsed for their field's type first. Unknown
        names and bad values raise ``ValueError`` naming the field. Older names (``engine``,
        a top-level ``p_env``) are read with a ``DeprecationWarning``.
        """
        flat = _current_names(overrides)
        unknown = sorted(k for k in flat if k not in _ANNOTATIONS)
        if unknown:
            top = sorted(_TOP)
            raise ValueError(f"unknown training config field(s): {', '.join(unknown)}; known: "
                             f"{', '.join(top)}, env.<{'|'.join(sorted(_ENV))}>")
        if text:
            flat = {k: _parse_text(k, v) for k, v in flat.items()}
        nested: dict[str, Any] = {}
        for key, value in flat.items():
            head, _, sub = key.partition(".")
            if sub:
                nested.setdefault(head, {})[sub] = value
            else:
                nested[head] = value
        clean = _validate(_overrides_model(), nested)
        env = clean.pop("env", None)
        if env is not None:
            try:
                clean["env"] = replace(self.env, **env)
            except ValueError as err:
                raise ValueError(f"env: {err}") from None
        return replace(self, **clean)

    def resume_differences(self, other: TrainConfig) -> dict[str, Any]:
        """Fields (``env.*`` one by one) whose value in ``other`` differs from this config's
        and would make a resumed run a different run, with ``other``'s values."""
        free = {"epochs", "checkpoint_every", "threads", "device", "learner"}
        mine, theirs = _flatten(self.to_dict()), _flatten(other.to_dict())
        return {k: v for k, v in theirs.items() if k not in free and mine.get(k) != v}

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> TrainConfig:
        """Read a saved config (``config.json``, a checkpoint's, a job's), older flat ones
        included (``engine``, a top-level ``p_env``). A variant field it lacks was written
        before that field existed, so it takes the variant that was trained then
        (:data:`_BEFORE_VARIANTS`), not today's default."""
        legacy = {k: v for k, v in _BEFORE_VARIANTS.items() if k not in data}
        return cls().with_overrides({**data, **legacy})

    def save(self, path: str | Path) -> None:
        with atomic_write(path, "w") as f:
            f.write(json.dumps(self.to_dict(), indent=2) + "\n")


# -- validation -------------------------------------------------------------------------------
_STRICT = ConfigDict(strict=True, allow_inf_nan=False, extra="forbid")
_LAX = ConfigDict(strict=False, allow_inf_nan=False)
_TOP = {f.name: get_type_hints(TrainConfig)[f.name] for f in fields(TrainConfig)}
_ENV = {f.name: get_type_hints(NavConfig)[f.name] for f in fields(NavConfig)}
_ANNOTATIONS = {**_TOP, **{f"env.{k}": v for k, v in _ENV.items()}}
_RENAMED = {"engine": "learner", "p_env": "env.p_env"}  # older names -> current ones
# what a saved config that predates a variant field was trained with
_BEFORE_VARIANTS = {"bc_reduction": "mean", "actor_q": "q1", "placement": "scenario"}


@cache
def _overrides_model() -> type:
    """A pydantic model of every field, all optional, ``env`` a model of NavConfig's."""
    env = create_model("EnvOverrides", __config__=_STRICT,
                       **{k: (t, None) for k, t in _ENV.items()})
    top = {k: (env if k == "env" else t, None) for k, t in _TOP.items()}
    return create_model("TrainOverrides", __config__=_STRICT, **top)


def _current_names(overrides: dict[str, Any]) -> dict[str, Any]:
    """Overrides under today's names; ``env`` given as a dict is spread into ``env.*``."""
    out: dict[str, Any] = {}
    for key, value in overrides.items():
        if key in _RENAMED:
            new = _RENAMED[key]
            warnings.warn(f"training config field {key!r} is now {new!r}", DeprecationWarning,
                          stacklevel=3)
            if new in overrides and overrides[new] != value:
                raise ValueError(f"{key} ({value!r}) and {new} ({overrides[new]!r}) disagree")
            key = new
        if key == "env" and isinstance(value, dict):
            out.update({f"env.{k}": v for k, v in value.items()})
        else:
            out[key] = value
    return out


def _parse_text(name: str, value: Any) -> Any:
    """A value typed by a person, parsed for the field's type (strings only; a list's string
    items one by one; everything else is left to the strict validation)."""
    annotation = _ANNOTATIONS[name]
    if get_origin(annotation) is tuple:
        item = get_args(annotation)[0]
        if isinstance(value, str):
            value = [v for v in value.strip().strip("[]()").split(",") if v.strip()]
        if isinstance(value, list | tuple):
            return [_lax(name, item, v) for v in value]
        return value
    return _lax(name, annotation, value)


def _lax(name: str, annotation: Any, value: Any) -> Any:
    if not isinstance(value, str):
        return value
    try:
        return TypeAdapter(annotation, config=_LAX).validate_strings(value.strip())
    except ValidationError as err:
        raise ValueError(f"{name}: {_message(err.errors()[0])}") from None


def _validate(model: type, data: dict[str, Any]) -> dict[str, Any]:
    """Strict validation in JSON mode (the REST API's overrides are JSON: arrays are tuples
    there, integers are floats where a float is due)."""
    try:
        doc = json.dumps(data, allow_nan=True)
        return model.model_validate_json(doc).model_dump(exclude_unset=True)
    except ValidationError as err:
        raise ValueError("; ".join(f"{'.'.join(str(p) for p in e['loc'])}: {_message(e)}"
                                   for e in err.errors())) from None
    except TypeError as err:  # not JSON at all (an object of some class)
        raise ValueError(f"training config overrides must be JSON values: {err}") from None


def _message(error: dict) -> str:
    msg = error["msg"]
    return f"{msg[:1].lower()}{msg[1:]}, got {error['input']!r}"


def _flatten(d: dict[str, Any], prefix: str = "") -> dict[str, Any]:
    out = {}
    for k, v in d.items():
        if isinstance(v, dict):
            out.update(_flatten(v, f"{prefix}{k}."))
        else:
            out[f"{prefix}{k}"] = v
    return out


def _fast() -> TrainConfig:
    # 60 epochs of 2500 interactions = 30 k updates after a 5 k-step pre-fill; switch epochs at
    # the paper's fractions of the run. fast = today's variants until measured: the BC mean, the
    # actor through Q1 and episodes around the scenarios (the paper preset has Eq. 3, Eq. 4 and
    # episodes around the demos), until issue 12's comparison at this schedule is run
    # (docs/decisions/learner-equations.md); the fixed-seed golden run records these.
    epochs = 60
    return TrainConfig(prefill_steps=5_000, epochs=epochs, steps_per_epoch=2500,
                       lambda_switch_epoch=round(epochs * 350 / 800),
                       lr_drop_epoch=round(epochs * 650 / 800), checkpoint_every=5,
                       bc_reduction="mean", actor_q="q1", placement="scenario")


PRESETS: dict[str, TrainConfig] = {"paper": TrainConfig(), "fast": _fast()}


def preset(name: str, overrides: dict[str, Any] | None = None, *,
           text: bool = False) -> TrainConfig:
    """A preset by name with optional field overrides (see :meth:`TrainConfig.with_overrides`;
    ``text``: string values typed by a person, as ``--set`` gives them)."""
    if name not in PRESETS:
        raise ValueError(f"unknown preset {name!r}; available: {', '.join(PRESETS)}")
    return PRESETS[name].with_overrides(overrides or {}, text=text)
