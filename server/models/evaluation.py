"""The evaluation session's records: a participant's prepared evaluation, its stored episodes and
the ratings made in it (seed paper, "User Study", the second appointment).

- :class:`Evaluation`: one per participant. The order of the conditions and the labels shown
  ("Robot A".."C") are fixed at preparation and never change; the approved policy per layout;
  the queue task's status; the experimenter's opening; where the participant is (``cursor``, an
  index into :class:`study.protocol.EvaluationPlan` steps).
- :class:`EvaluationEpisode`: one stored episode per condition x layout x scenario, with its
  provenance (controller, checkpoint hash or planner parameters, layout hash, scenario, seed,
  start, goal), the full trajectory, the outcome and the metrics.
- :class:`EvaluationRating`: one per answered questionnaire of the session, with what the
  analysis needs beside the answers (condition, position, label shown, session, episodes
  rated, when the condition was first shown and when it was rated); the answers themselves are
  ordinary :class:`~server.models.core.SurveyResponse` rows, linked through
  :class:`EvaluationRatingResponse`.
"""

from __future__ import annotations

from datetime import datetime
from enum import StrEnum
from typing import Any

from sqlalchemy import JSON, CheckConstraint, Float, ForeignKey, Integer, String, Text
from sqlalchemy import UniqueConstraint as Unique
from sqlalchemy.orm import Mapped, mapped_column

from server.models.core import Base, one_of, utcnow
from study.conditions import OrderDesign, sql_check


class EvaluationStatus(StrEnum):
    """Where a prepared evaluation's episodes are."""

    COMPUTING = "computing"  # the queue task has not stored them all yet
    READY = "ready"  # every episode is stored
    FAILED = "failed"  # the task failed (``error`` says why); preparing again retries


class Evaluation(Base):
    __tablename__ = "evaluation"
    id: Mapped[int] = mapped_column(primary_key=True)
    participant_id: Mapped[int] = mapped_column(
        ForeignKey("participant.id", ondelete="CASCADE"), unique=True)
    design: Mapped[str] = mapped_column(String(20))  # the study's design when prepared
    rank: Mapped[int] = mapped_column(Integer)  # enrolment rank the order was drawn for
    order: Mapped[list[Any]] = mapped_column(JSON)  # conditions, first watched first
    labels: Mapped[dict[str, Any]] = mapped_column(JSON)  # condition -> "Robot A".."C"
    policy_ids: Mapped[dict[str, Any]] = mapped_column(JSON)  # layout -> approved policy id
    playback_speed: Mapped[float] = mapped_column(Float, default=1.0)  # 1 = real speed
    status: Mapped[str] = mapped_column(String(20), default=EvaluationStatus.COMPUTING)
    error: Mapped[str | None] = mapped_column(Text, default=None)
    cursor: Mapped[int] = mapped_column(Integer, default=0)  # the next step of the plan
    session_id: Mapped[int | None] = mapped_column(
        ForeignKey("study_session.id", ondelete="SET NULL"), default=None)
    prepared_by: Mapped[str] = mapped_column(String(100))
    prepared_at: Mapped[datetime] = mapped_column(default=utcnow)
    computed_at: Mapped[datetime | None] = mapped_column(default=None)
    opened_at: Mapped[datetime | None] = mapped_column(default=None)
    finished_at: Mapped[datetime | None] = mapped_column(default=None)

    __table_args__ = (one_of("status", EvaluationStatus, name="status"),
                      one_of("design", OrderDesign, name="design"),
                      CheckConstraint("playback_speed > 0", name="playback_speed"))


class EvaluationEpisode(Base):
    __tablename__ = "evaluation_episode"
    id: Mapped[int] = mapped_column(primary_key=True)
    evaluation_id: Mapped[int] = mapped_column(
        ForeignKey("evaluation.id", ondelete="CASCADE"), index=True)
    condition: Mapped[str] = mapped_column(String(50))
    layout: Mapped[str] = mapped_column(String(50))
    scenario: Mapped[int] = mapped_column(Integer)
    # {"kind": "policy", "policy_id", "checkpoint_sha256", "demo_set_hash"} or
    # {"kind": "planner", "name", "params"}
    controller: Mapped[dict[str, Any]] = mapped_column()
    layout_hash: Mapped[str] = mapped_column(String(64))
    seed: Mapped[int] = mapped_column(Integer)
    start: Mapped[list[Any]] = mapped_column(JSON)  # x, y, yaw
    goal: Mapped[list[Any]] = mapped_column(JSON)  # x, y
    human: Mapped[list[Any]] = mapped_column(JSON)  # x, y, facing
    outcome: Mapped[str] = mapped_column(String(20))
    steps: Mapped[int] = mapped_column(Integer)
    trajectory: Mapped[list[Any]] = mapped_column(JSON)  # [[t, x, y, yaw, v, omega], ...]
    metrics: Mapped[dict[str, Any]] = mapped_column()
    created_at: Mapped[datetime] = mapped_column(default=utcnow)

    __table_args__ = (Unique("evaluation_id", "condition", "layout", "scenario",
                             name="evaluation_episode_key"),
                      CheckConstraint(f"condition IS NOT NULL AND ({sql_check('condition')})",
                                      name="condition"))


class EvaluationRating(Base):
    __tablename__ = "evaluation_rating"
    id: Mapped[int] = mapped_column(primary_key=True)
    evaluation_id: Mapped[int] = mapped_column(
        ForeignKey("evaluation.id", ondelete="CASCADE"), index=True)
    participant_id: Mapped[int] = mapped_column(
        ForeignKey("participant.id", ondelete="CASCADE"), index=True)
    session_id: Mapped[int | None] = mapped_column(
        ForeignKey("study_session.id", ondelete="SET NULL"), default=None)
    questionnaire: Mapped[str] = mapped_column(String(50))
    condition: Mapped[str | None] = mapped_column(String(50), default=None)
    position: Mapped[int | None] = mapped_column(Integer, default=None)  # 1..3 in the order
    label: Mapped[str | None] = mapped_column(String(20), default=None)  # "Robot A".. shown
    episodes_rated: Mapped[list[Any]] = mapped_column(JSON)  # evaluation_episode ids
    shown_at: Mapped[datetime | None] = mapped_column(default=None)  # its first episode began
    created_at: Mapped[datetime] = mapped_column(default=utcnow)  # the answers' commit

    __table_args__ = (Unique("evaluation_id", "questionnaire", "condition",
                             name="evaluation_rating_key"),
                      CheckConstraint(sql_check("condition"), name="condition"))


class EvaluationRatingResponse(Base):
    """Which survey answers a rating is made of."""

    __tablename__ = "evaluation_rating_response"
    id: Mapped[int] = mapped_column(primary_key=True)
    rating_id: Mapped[int] = mapped_column(
        ForeignKey("evaluation_rating.id", ondelete="CASCADE"), index=True)
    response_id: Mapped[int] = mapped_column(
        ForeignKey("survey_response.id", ondelete="CASCADE"), unique=True)


class EvaluationView(Base):
    """One episode shown to the participant (a watch-again is another row): when and how."""

    __tablename__ = "evaluation_view"
    id: Mapped[int] = mapped_column(primary_key=True)
    evaluation_id: Mapped[int] = mapped_column(
        ForeignKey("evaluation.id", ondelete="CASCADE"), index=True)
    episode_id: Mapped[int] = mapped_column(
        ForeignKey("evaluation_episode.id", ondelete="CASCADE"), index=True)
    session_id: Mapped[int | None] = mapped_column(
        ForeignKey("study_session.id", ondelete="SET NULL"), default=None)
    view: Mapped[str] = mapped_column(String(20))  # eye or overview when it started
    started_at: Mapped[datetime] = mapped_column(default=utcnow)


__all__ = ["EvaluationStatus", "Evaluation", "EvaluationEpisode", "EvaluationRating",
           "EvaluationRatingResponse", "EvaluationView"]
