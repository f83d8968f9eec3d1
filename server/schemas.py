"""API schemas, named by role (``...Create`` in, ``...Public`` out)."""

from __future__ import annotations

import math
import re
from datetime import datetime
from typing import Annotated, Any

from fastapi import Query
from pydantic import (
    AliasChoices,
    AliasPath,
    AllowInfNan,
    BaseModel,
    ConfigDict,
    Field,
    StrictBool,
    StrictFloat,
    StrictInt,
    WithJsonSchema,
    field_validator,
)

from demos.stroke import Stroke
from server.models import TRAINING_PRESET_DEFAULT, JobStatus, SessionKind
from server.models.scene_order import SCENE_ORDER_DEFAULT
from study.conditions import Condition, OrderDesign, parse_condition
from study.protocol import (
    DEMOS_PER_SCENARIO_DEFAULT,
    DEMOS_PER_SCENARIO_MAX,
    DEMOS_PER_SCENARIO_MIN,
)
from study.questionnaires import LIKERT


class _In(BaseModel):
    model_config = ConfigDict(extra="forbid")


class _Out(BaseModel):
    model_config = ConfigDict(from_attributes=True)


class LoginRequest(_In):
    username: str = Field(min_length=1, max_length=100)
    password: str = Field(min_length=1, max_length=200)


class TokenPublic(BaseModel):
    token: str
    token_type: str = "bearer"


class StudyCreate(_In):
    name: str = Field(min_length=1, max_length=200)
    description: str = Field(default="", max_length=5000)
    demos_per_scenario: StrictInt = Field(
        default=DEMOS_PER_SCENARIO_DEFAULT, ge=DEMOS_PER_SCENARIO_MIN, le=DEMOS_PER_SCENARIO_MAX,
        # the API's first name for it is still accepted (deprecated)
        validation_alias=AliasChoices("demos_per_scenario", "demos_per_pair"),
        description="kept demos per scenario (person position-orientation pair), 3-5")
    training_preset: str = Field(
        default=TRAINING_PRESET_DEFAULT, min_length=1, max_length=20,
        description="trainer preset of the study's jobs that name none (paper, fast)")
    scene_order: OrderDesign = Field(
        default=SCENE_ORDER_DEFAULT, description="order of the demonstration session's "
        "(layout, scenario) pairs: fixed (the layout files' order) or counterbalanced "
        "(balanced Latin squares over enrolment order)")


class StudyPublic(_Out):
    id: int
    name: str
    description: str
    demos_per_scenario: int
    training_preset: str
    scene_order: OrderDesign = Field(default=SCENE_ORDER_DEFAULT,  # no row: the default
                                     validation_alias=AliasPath("scene_order_row", "design"))
    created_at: datetime


class ParticipantCreate(_In):
    # the pattern is documented here and checked by the service (services.participants.CODE_RE),
    # which says what a code may be in its own words
    code: str | None = Field(default=None, max_length=32,
                             description="pseudonym such as P07; generated when omitted",
                             json_schema_extra={"pattern": "^[A-Za-z0-9_-]{1,32}$"})


class ParticipantCreated(BaseModel):
    id: int
    code: str
    invite_token: str = Field(description="shown once; only its hash is stored")
    invite_url: str


class ParticipantPublic(_Out):
    id: int
    study_id: int
    code: str
    consent_at: datetime | None
    created_at: datetime


class DemographicsCreate(_In):
    answers: dict[str, str] = Field(description="item id -> one of its options (see the "
                                    "demographics questionnaire)")


class DemographicsPublic(BaseModel):
    participant_id: int
    demographics: dict[str, str] | None


class SessionCreate(_In):
    kind: SessionKind


class SessionPublic(_Out):
    id: int
    participant_id: int
    kind: SessionKind
    started_at: datetime
    ended_at: datetime | None


class DemoPublic(_Out):
    id: int
    participant_id: int
    session_id: int | None
    layout: str
    scenario: int
    view: str | None
    kept: bool
    summary: dict[str, Any]
    processing_version: int
    layout_hash: str | None = Field(default=None, description="content hash of the layout "
                                    "file it was processed in (None: stored before 0010)")
    n_transitions: int
    created_at: datetime


class DemoPatch(_In):
    kept: StrictBool


# -- strict JSON types (issue 19 item 13): a request's numbers are JSON numbers, its booleans
# JSON booleans; ``true`` is no scenario 1 and ``"0.2"`` no speed -------------------------------
Number = Annotated[StrictFloat, AllowInfNan(False)]  # an int or float, finite; never a bool


_Points = list[tuple[Number, Number, Number]]
for _limit in Stroke.model_fields["points"].metadata:  # the stroke's own limits (a point cap)
    _Points = Annotated[_Points, _limit]


class StrokeCreate(Stroke):
    """A stroke as the REST API takes it: the same fields and limits as
    :class:`demos.stroke.Stroke`, with JSON types exactly (the scene and the CLI build their
    strokes in code)."""

    scenario: StrictInt = Field(ge=0, description=Stroke.model_fields["scenario"].description)
    points: _Points = Field(description=Stroke.model_fields["points"].description)


# (decision) bounds of a job's overrides that the trainer's own check leaves open: a run longer
# than 10x the paper's schedule (800 epochs of 5000 interactions) is a typo, not a study
OVERRIDE_MAX = {"epochs": 8_000, "steps_per_epoch": 500_000, "prefill_steps": 5_000_000,
                "eval_episodes": 1_000, "buffer_size": 50_000_000, "num_envs": 256,
                "checkpoint_every": 8_000, "threads": 256}
# a torch device a worker can be asked for; a device this API's machine lacks may exist on a
# worker's, so only the name is checked here
DEVICE_RE = re.compile(r"^(cpu|cuda(:\d{1,2})?|mps)$")


def _finite(value: Any, where: str) -> None:
    if isinstance(value, float) and not math.isfinite(value):
        raise ValueError(f"{where}: must be a finite number, got {value!r}")
    if isinstance(value, dict):
        for k, v in value.items():
            _finite(v, f"{where}.{k}")
    if isinstance(value, list):
        for v in value:
            _finite(v, where)


class JobCreate(_In):
    layout: str = Field(min_length=1, max_length=50)
    preset: str | None = Field(default=None, min_length=1, max_length=20,
                               description="trainer preset; omitted: the study's")
    overrides: dict[str, Any] = Field(
        default_factory=dict, description="training config fields, by name; JSON types "
        f"exactly, finite numbers; device cpu, cuda[:N] or mps; bounds {OVERRIDE_MAX}")

    @field_validator("overrides")
    @classmethod
    def _sane_overrides(cls, value: dict[str, Any]) -> dict[str, Any]:
        for key, v in value.items():
            _finite(v, key)
        device = value.get("device")
        if device is not None and not (isinstance(device, str) and DEVICE_RE.match(device)):
            raise ValueError(f"device: unknown torch device {device!r}; use cpu, cuda, "
                             "cuda:N or mps")
        for key, most in OVERRIDE_MAX.items():
            v = value.get(key)
            if isinstance(v, int) and not isinstance(v, bool) and v > most:
                raise ValueError(f"{key}: at most {most:_}, got {v:_}")
        return value


class Progress(BaseModel):
    epoch: int
    total: int


class JobPublic(BaseModel):
    id: int
    participant_id: int
    layout: str
    preset: str
    status: JobStatus
    progress: Progress
    latest_metrics: dict[str, Any] | None = None
    policy_id: int | None = None
    error: str | None = None
    worker: str | None = None
    created_at: datetime
    started_at: datetime | None = None
    finished_at: datetime | None = None


class PolicyPublic(_Out):
    id: int
    participant_id: int
    job_id: int | None
    layout: str
    preset: str | None = Field(default=None, description="the trainer preset of its job "
                               "(None once the job is gone)")
    variants: dict[str, Any] = Field(
        default_factory=dict, description="the learner's named variant options it was trained "
        "with (a subset of config)")
    config: dict[str, Any]
    demo_set_hash: str
    layout_hash: str | None = Field(default=None, description="content hash of the layout it "
                                    "was trained in (None: trained before 0010)")
    seed: int
    code_version: str
    fidelity: dict[str, Any] | None
    created_at: datetime
    files: list[str] = Field(default_factory=list)


class SurveyCreate(_In):
    questionnaire: str = Field(min_length=1, max_length=50)
    session_id: int | None = None
    condition: Condition | None = Field(default=None, description="for per-condition "
                                        "questionnaires: the controller just watched")
    # the 1-5 range is documented here and checked by the survey service (its message names
    # the item and the score)
    answers: dict[str, Annotated[StrictInt, WithJsonSchema(
        {"type": "integer", "minimum": min(LIKERT), "maximum": max(LIKERT)})]] = Field(
        description="item id -> score 1-5 (integers only)")

    @field_validator("condition", mode="before")
    @classmethod
    def _known_condition(cls, value: object) -> object:
        # the message names a rejected (short) value, not only the valid ones
        return parse_condition(value) if isinstance(value, str) and len(value) <= 50 else value


class SurveyPublic(BaseModel):
    questionnaire: str
    condition: Condition | None
    stored: int


# -- lists (issue 19 item 11): paginated, newest last (by id, which is never reused) ------------
Limit = Annotated[int, Query(ge=1, le=200, description="at most this many items")]
Offset = Annotated[int, Query(ge=0, description="skip this many items first")]


class _Page(BaseModel):
    total: int = Field(description="how many items there are in all")
    limit: int
    offset: int


class JobsPublic(_Page):
    items: list[JobPublic]


class PoliciesPublic(_Page):
    items: list[PolicyPublic]


class SessionsPublic(_Page):
    items: list[SessionPublic]


class ScenarioProgress(BaseModel):
    scenario: int
    kept: int = Field(description="kept demonstrations")
    discarded: int
    needed: int = Field(description="kept demonstrations still missing (0: done)")


class LayoutProgress(BaseModel):
    layout: str
    scenarios: list[ScenarioProgress]
    complete: bool = Field(description="every scenario has the study's kept demos")


class QuestionnaireDone(BaseModel):
    questionnaire: str
    condition: Condition | None
    answers: int = Field(description="items answered")


class ParticipantProgress(BaseModel):
    participant_id: int
    demos_per_scenario: int
    layouts: list[LayoutProgress]
    questionnaires: list[QuestionnaireDone]
    demographics: bool = Field(description="the demographics form was answered")
