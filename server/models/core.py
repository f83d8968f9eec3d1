"""Database models (SQLAlchemy 2.0, typed ``Mapped`` columns).

Participants are pseudonymous: a code such as ``P07`` and a hashed invite token; the optional
demographics are the only other personal data, and withdrawal deletes the participant's rows
(cascades) and files. Audit events keep who did what to which record, never personal data.
"""

from __future__ import annotations

from datetime import UTC, datetime
from enum import StrEnum
from typing import Any

from sqlalchemy import (
    JSON,
    CheckConstraint,
    DateTime,
    ForeignKey,
    Integer,
    LargeBinary,
    MetaData,
    String,
    Text,
    UniqueConstraint,
)
from sqlalchemy.orm import DeclarativeBase, Mapped, mapped_column, relationship
from sqlalchemy.types import TypeDecorator

from study.conditions import ORDER_DESIGN_DEFAULT, OrderDesign, sql_check
from study.protocol import DEMOS_PER_SCENARIO_DEFAULT, demos_per_scenario_sql_check

# A new study trains with the seed paper's method and schedule (trainer.config's ``paper``
# preset). No CHECK on the column: presets are code (trainer.config.PRESETS), so the service
# validates the name, and a new preset needs no migration.
TRAINING_PRESET_DEFAULT = "paper"

NAMING = {
    "ix": "ix_%(column_0_label)s",
    "uq": "uq_%(table_name)s_%(column_0_name)s",
    "ck": "ck_%(table_name)s_%(constraint_name)s",
    "fk": "fk_%(table_name)s_%(column_0_name)s_%(referred_table_name)s",
    "pk": "pk_%(table_name)s",
}



class JobStatus(StrEnum):
    """Where a training job is; the last three are final."""

    QUEUED = "queued"
    RUNNING = "running"
    SUCCEEDED = "succeeded"
    FAILED = "failed"
    CANCELLED = "cancelled"


FINAL_STATUSES = (JobStatus.SUCCEEDED, JobStatus.FAILED, JobStatus.CANCELLED)


class SessionKind(StrEnum):
    """What a participant's session is for."""

    DEMONSTRATION = "demonstration"
    EVALUATION = "evaluation"
    REAL_ROBOT = "real_robot"


def one_of(column: str, values: type[StrEnum], name: str) -> CheckConstraint:
    """A check constraint that keeps ``column`` to the enum's values."""
    listed = ", ".join(f"'{v.value}'" for v in values)
    return CheckConstraint(f"{column} IN ({listed})", name=name)


def utcnow() -> datetime:
    return datetime.now(UTC)


class UTCDateTime(TypeDecorator):
    """Timezone-aware UTC timestamps (SQLite stores naive values; they are read back as UTC)."""

    impl = DateTime(timezone=True)
    cache_ok = True

    def process_bind_param(self, value: datetime | None, dialect: object) -> datetime | None:
        if value is None:
            return None
        if value.tzinfo is None:
            raise ValueError("naive datetime; use timezone-aware UTC times")
        return value.astimezone(UTC)

    def process_result_value(self, value: datetime | None, dialect: object) -> datetime | None:
        if value is not None and value.tzinfo is None:
            value = value.replace(tzinfo=UTC)
        return value


class Base(DeclarativeBase):
    metadata = MetaData(naming_convention=NAMING)
    type_annotation_map = {datetime: UTCDateTime(), dict[str, Any]: JSON}

    def __init_subclass__(cls, **kwargs: Any) -> None:
        super().__init_subclass__(**kwargs)
        # Ids are never reused, on any table, in any models module (a reused id once filed a
        # withdrawn participant's demos under another participant's training job). SQLite
        # reuses the highest deleted rowid unless the table is AUTOINCREMENT; PostgreSQL's
        # SERIAL sequences never go back by design.
        table = getattr(cls, "__table__", None)
        if table is not None:
            table.dialect_kwargs["sqlite_autoincrement"] = True


class Study(Base):
    __tablename__ = "study"
    id: Mapped[int] = mapped_column(primary_key=True)
    name: Mapped[str] = mapped_column(String(200), unique=True)
    description: Mapped[str] = mapped_column(Text, default="")
    demos_per_scenario: Mapped[int] = mapped_column(Integer,
                                                    default=DEMOS_PER_SCENARIO_DEFAULT)
    codes_issued: Mapped[int] = mapped_column(Integer, default=0)  # P01.. never reused
    # the trainer preset its jobs use when a job names none (a new study: the paper's schedule)
    training_preset: Mapped[str] = mapped_column(String(20), default=TRAINING_PRESET_DEFAULT)
    # the evaluation session's order design (study.conditions.OrderDesign); CHECKed in 0006
    condition_order: Mapped[str] = mapped_column(String(20), default=ORDER_DESIGN_DEFAULT)
    created_at: Mapped[datetime] = mapped_column(default=utcnow)
    participants: Mapped[list[Participant]] = relationship(
        back_populates="study", cascade="all, delete-orphan", passive_deletes=True)

    __table_args__ = (CheckConstraint(demos_per_scenario_sql_check("demos_per_scenario"),
                                      name="demos_per_scenario"),
                      one_of("condition_order", OrderDesign, name="condition_order"))


class Experimenter(Base):
    __tablename__ = "experimenter"
    id: Mapped[int] = mapped_column(primary_key=True)
    username: Mapped[str] = mapped_column(String(100), unique=True)
    password_hash: Mapped[str] = mapped_column(String(300))
    is_admin: Mapped[bool] = mapped_column(default=False)  # accounts + every study (membership)
    created_at: Mapped[datetime] = mapped_column(default=utcnow)
    tokens: Mapped[list[ApiToken]] = relationship(
        back_populates="experimenter", cascade="all, delete-orphan", passive_deletes=True)


class ApiToken(Base):
    """An experimenter's bearer token (from login, or created for scripts); stored hashed."""

    __tablename__ = "api_token"
    id: Mapped[int] = mapped_column(primary_key=True)
    experimenter_id: Mapped[int] = mapped_column(
        ForeignKey("experimenter.id", ondelete="CASCADE"), index=True)
    token_hash: Mapped[str] = mapped_column(String(64), unique=True)
    created_at: Mapped[datetime] = mapped_column(default=utcnow)
    expires_at: Mapped[datetime | None] = mapped_column(default=None)
    experimenter: Mapped[Experimenter] = relationship(back_populates="tokens")


class Participant(Base):
    __tablename__ = "participant"
    id: Mapped[int] = mapped_column(primary_key=True)
    study_id: Mapped[int] = mapped_column(ForeignKey("study.id", ondelete="CASCADE"), index=True)
    code: Mapped[str] = mapped_column(String(32))
    invite_token_hash: Mapped[str] = mapped_column(String(64), unique=True)
    consent_at: Mapped[datetime | None] = mapped_column(default=None)
    withdrawn_at: Mapped[datetime | None] = mapped_column(default=None)
    demographics: Mapped[dict[str, Any] | None] = mapped_column(default=None)
    created_at: Mapped[datetime] = mapped_column(default=utcnow)
    study: Mapped[Study] = relationship(back_populates="participants")

    __table_args__ = (UniqueConstraint("study_id", "code", name="study_code"),)


class StudySession(Base):
    __tablename__ = "study_session"
    id: Mapped[int] = mapped_column(primary_key=True)
    participant_id: Mapped[int] = mapped_column(
        ForeignKey("participant.id", ondelete="CASCADE"), index=True)
    kind: Mapped[str] = mapped_column(String(20))
    started_at: Mapped[datetime] = mapped_column(default=utcnow)
    ended_at: Mapped[datetime | None] = mapped_column(default=None)

    __table_args__ = (one_of("kind", SessionKind, name="kind"),)


class Demonstration(Base):
    __tablename__ = "demonstration"
    id: Mapped[int] = mapped_column(primary_key=True)
    participant_id: Mapped[int] = mapped_column(
        ForeignKey("participant.id", ondelete="CASCADE"), index=True)
    session_id: Mapped[int | None] = mapped_column(
        ForeignKey("study_session.id", ondelete="SET NULL"), default=None)
    layout: Mapped[str] = mapped_column(String(50))
    scenario: Mapped[int] = mapped_column(Integer)
    view: Mapped[str | None] = mapped_column(String(32), default=None)
    stroke: Mapped[dict[str, Any]] = mapped_column()  # the raw stroke JSON
    summary: Mapped[dict[str, Any]] = mapped_column()  # the processing summary
    kept: Mapped[bool] = mapped_column(default=True)
    processing_version: Mapped[int] = mapped_column(Integer)
    # the content hash of the layout file it was processed in (sim.layout.Layout.content_hash);
    # None for rows stored before hashes were recorded (migration 0010)
    layout_hash: Mapped[str | None] = mapped_column(String(64), default=None)
    n_transitions: Mapped[int] = mapped_column(Integer)
    transitions: Mapped[bytes] = mapped_column(LargeBinary)  # .npz of the Transitions arrays
    created_at: Mapped[datetime] = mapped_column(default=utcnow)


class TrainingJob(Base):
    __tablename__ = "training_job"
    id: Mapped[int] = mapped_column(primary_key=True)
    participant_id: Mapped[int] = mapped_column(
        ForeignKey("participant.id", ondelete="CASCADE"), index=True)
    layout: Mapped[str] = mapped_column(String(50))
    preset: Mapped[str] = mapped_column(String(20))
    config: Mapped[dict[str, Any]] = mapped_column()  # the full TrainConfig
    status: Mapped[str] = mapped_column(String(20), default=JobStatus.QUEUED)
    epoch: Mapped[int] = mapped_column(Integer, default=0)
    total_epochs: Mapped[int] = mapped_column(Integer)
    error: Mapped[str | None] = mapped_column(Text, default=None)
    worker: Mapped[str | None] = mapped_column(String(100), default=None)  # "host:pid"
    heartbeat_at: Mapped[datetime | None] = mapped_column(default=None)  # last sign of life
    cancel_requested: Mapped[bool] = mapped_column(default=False)
    created_at: Mapped[datetime] = mapped_column(default=utcnow)
    started_at: Mapped[datetime | None] = mapped_column(default=None)
    finished_at: Mapped[datetime | None] = mapped_column(default=None)
    metrics: Mapped[list[EpochMetric]] = relationship(
        back_populates="job", cascade="all, delete-orphan", passive_deletes=True,
        order_by="EpochMetric.epoch")

    __table_args__ = (one_of("status", JobStatus, name="status"),)


class EpochMetric(Base):
    __tablename__ = "epoch_metric"
    id: Mapped[int] = mapped_column(primary_key=True)
    job_id: Mapped[int] = mapped_column(ForeignKey("training_job.id", ondelete="CASCADE"),
                                        index=True)
    epoch: Mapped[int] = mapped_column(Integer)
    values: Mapped[dict[str, Any]] = mapped_column()
    job: Mapped[TrainingJob] = relationship(back_populates="metrics")

    __table_args__ = (UniqueConstraint("job_id", "epoch", name="job_epoch"),)


class Policy(Base):
    __tablename__ = "policy"
    id: Mapped[int] = mapped_column(primary_key=True)
    participant_id: Mapped[int] = mapped_column(
        ForeignKey("participant.id", ondelete="CASCADE"), index=True)
    job_id: Mapped[int | None] = mapped_column(
        ForeignKey("training_job.id", ondelete="SET NULL"), default=None, unique=True)
    layout: Mapped[str] = mapped_column(String(50))
    directory: Mapped[str] = mapped_column(String(500))  # relative to the data dir
    config: Mapped[dict[str, Any]] = mapped_column()
    demo_set_hash: Mapped[str] = mapped_column(String(64))
    # the content hash of the layout it was trained in (None: trained before migration 0010)
    layout_hash: Mapped[str | None] = mapped_column(String(64), default=None)
    seed: Mapped[int] = mapped_column(Integer)
    code_version: Mapped[str] = mapped_column(String(50))
    fidelity: Mapped[dict[str, Any] | None] = mapped_column(default=None)
    created_at: Mapped[datetime] = mapped_column(default=utcnow)


class SurveyResponse(Base):
    """One answer: a Likert score for one item of one questionnaire (and condition)."""

    __tablename__ = "survey_response"
    id: Mapped[int] = mapped_column(primary_key=True)
    participant_id: Mapped[int] = mapped_column(
        ForeignKey("participant.id", ondelete="CASCADE"), index=True)
    session_id: Mapped[int | None] = mapped_column(
        ForeignKey("study_session.id", ondelete="SET NULL"), default=None)
    questionnaire: Mapped[str] = mapped_column(String(50))
    condition: Mapped[str | None] = mapped_column(String(50), default=None)
    item: Mapped[str] = mapped_column(String(100))
    score: Mapped[int] = mapped_column(Integer)
    created_at: Mapped[datetime] = mapped_column(default=utcnow)

    __table_args__ = (CheckConstraint("score BETWEEN 1 AND 5", name="score"),
                      CheckConstraint(sql_check("condition"), name="condition"))


class AuditEvent(Base):
    """Who did what to which record. ``detail`` never holds personal data."""

    __tablename__ = "audit_event"
    id: Mapped[int] = mapped_column(primary_key=True)
    actor: Mapped[str] = mapped_column(String(100))  # "experimenter:3", "participant:12", "system"
    action: Mapped[str] = mapped_column(String(100))
    record_type: Mapped[str] = mapped_column(String(50))
    record_id: Mapped[int | None] = mapped_column(Integer, default=None)
    detail: Mapped[dict[str, Any] | None] = mapped_column(default=None)
    created_at: Mapped[datetime] = mapped_column(default=utcnow)


__all__ = ["Base", "Study", "Experimenter", "ApiToken", "Participant", "StudySession",
           "Demonstration", "TrainingJob", "EpochMetric", "Policy", "SurveyResponse",
           "AuditEvent", "JobStatus", "FINAL_STATUSES", "SessionKind", "utcnow", "one_of",
           "NAMING", "TRAINING_PRESET_DEFAULT", "UTCDateTime"]
