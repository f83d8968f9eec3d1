"""The evaluation session: a study's condition order, preparing and opening a participant's
evaluation, its stored episodes, and the real-robot questionnaire.

The experimenter sees the order and the approach behind each label; a participant's own token
reaches only a blinded view of their progress (no approach name in anything they can reach).
"""

from __future__ import annotations

from typing import Literal

from pydantic import BaseModel, ConfigDict, Field

from server.api.routing import resource_router
from server.deps import CurrentExperimenter, PrincipalDep, SessionDep, SettingsDep, owned
from server.services import evaluation, participants, studies
from server.services.evaluation import PLAYBACK_SPEED_MAX
from server.worker import enqueue_evaluation
from study.conditions import OrderDesign

router = resource_router(tag="evaluation")
Design = Literal[tuple(d.value for d in OrderDesign)]


class ConditionOrderUpdate(BaseModel):
    model_config = ConfigDict(extra="forbid")
    condition_order: Design = Field(description="fixed (the paper's SC, DWA, Ours) or "
                                                "counterbalanced (all 6 orders per block of 6)")


class EvaluationCreate(BaseModel):
    model_config = ConfigDict(extra="forbid")
    policy_ids: dict[str, int] = Field(
        default_factory=dict, description="layout -> one of the participant's policies; a "
        "layout left out gets the newest that succeeded at the study's preset")
    playback_speed: float = Field(1.0, gt=0, le=PLAYBACK_SPEED_MAX,
                                  description="1 = real speed (participants); tests play faster")


class EvaluationOpen(BaseModel):
    model_config = ConfigDict(extra="forbid")
    playback_speed: float | None = Field(None, gt=0, le=PLAYBACK_SPEED_MAX)


class RealRobotSurvey(BaseModel):
    model_config = ConfigDict(extra="forbid")
    answers: dict[str, int] = Field(description="every item of the real_robot questionnaire, 1-5")


_409 = {409: {"description": "not possible in the evaluation's state; detail says why"}}


@router.put("/studies/{study_id}/condition-order", responses=_409)
def set_condition_order(study_id: int, body: ConditionOrderUpdate, db: SessionDep,
                        who: CurrentExperimenter) -> dict:
    """Set the study's order design (only while none of its evaluations is prepared)."""
    study = evaluation.set_condition_order(db, study=studies.get_study(db, study_id),
                                           design=body.condition_order, actor=who.actor)
    return {"study_id": study.id, "condition_order": study.condition_order}


@router.post("/participants/{participant_id}/evaluation", status_code=202, responses=_409)
def prepare_evaluation(participant_id: int, body: EvaluationCreate, db: SessionDep,
                       settings: SettingsDep, who: CurrentExperimenter) -> dict:
    """Approve one policy per layout, record the order and labels, and queue the episodes."""
    ev = evaluation.prepare(db, settings,
                            participant=participants.get_participant(db, participant_id),
                            policy_ids=body.policy_ids, playback_speed=body.playback_speed,
                            actor=who.actor)
    enqueue_evaluation(settings, ev.id)  # after the commit
    return evaluation.public(ev, blinded=False)


@router.get("/participants/{participant_id}/evaluation", responses=_409)
def get_evaluation(participant_id: int, db: SessionDep, who: PrincipalDep) -> dict:
    """The evaluation's state (a participant sees their progress only)."""
    owned(who, participant_id)
    ev = evaluation.require_evaluation(db, participants.get_participant(db, participant_id))
    return evaluation.public(ev, blinded=who.experimenter is None)


@router.post("/participants/{participant_id}/evaluation/open", responses=_409)
def open_evaluation(participant_id: int, db: SessionDep, who: CurrentExperimenter,
                    body: EvaluationOpen | None = None) -> dict:
    """Open the prepared evaluation: the invite link leads to it from now on."""
    ev = evaluation.open_evaluation(db, participant=participants.get_participant(
        db, participant_id), actor=who.actor, playback_speed=body.playback_speed if body else None)
    return evaluation.public(ev, blinded=False)


@router.get("/participants/{participant_id}/evaluation/episodes", responses=_409)
def list_episodes(participant_id: int, db: SessionDep, _: CurrentExperimenter,
                  trajectory: bool = False) -> list[dict]:
    """The stored episodes with their provenance (trajectories with ``trajectory=true``)."""
    ev = evaluation.require_evaluation(db, participants.get_participant(db, participant_id))
    keys = ("id", "condition", "layout", "scenario", "controller", "layout_hash", "seed",
            "start", "goal", "human", "outcome", "steps", "metrics", "created_at")
    return [{k: getattr(e, k) for k in keys} | (
        {"trajectory": e.trajectory} if trajectory else {}) for e in evaluation.episodes(db, ev)]


@router.get("/participants/{participant_id}/evaluation/ratings", responses=_409)
def list_ratings(participant_id: int, db: SessionDep, _: CurrentExperimenter) -> list[dict]:
    """The ratings made in the session, with condition, position, label and episodes rated."""
    ev = evaluation.require_evaluation(db, participants.get_participant(db, participant_id))
    keys = ("id", "questionnaire", "condition", "position", "label", "session_id",
            "episodes_rated", "shown_at", "created_at")
    return [{k: getattr(r, k) for k in keys} for r in evaluation.ratings(db, ev)]


@router.post("/participants/{participant_id}/real-robot-survey", status_code=201)
def real_robot_survey(participant_id: int, body: RealRobotSurvey, db: SessionDep,
                      who: CurrentExperimenter) -> dict:
    """Record a real-robot session with its questionnaire, entered by the experimenter."""
    rows = evaluation.record_real_robot(
        db, participant=participants.get_participant(db, participant_id), answers=body.answers,
        actor=who.actor)
    return {"questionnaire": "real_robot", "stored": len(rows), "session_id": rows[0].session_id}


@router.get("/studies/{study_id}/evaluation-episodes")
def export_episodes(study_id: int, db: SessionDep, _: CurrentExperimenter,
                    format: Literal["csv", "json"] = "csv"):  # noqa: A002 - the contract
    """Every stored evaluation episode of the study: provenance and navigation metrics."""
    import pandas as pd
    from fastapi.responses import PlainTextResponse

    from study.tables import to_csv

    studies.get_study(db, study_id)
    rows = evaluation.episode_rows(db, study_id=study_id)
    if format == "json":
        return {"study_id": study_id, "rows": rows}
    table = pd.DataFrame(rows, columns=list(rows[0]) if rows else list(
        evaluation.EPISODE_COLUMNS))
    return PlainTextResponse(to_csv(table), media_type="text/csv", headers={
        "Content-Disposition": f'attachment; filename="study_{study_id}_evaluation_episodes.csv"'})


@router.get("/studies/{study_id}/evaluation-metrics/analysis")
def analyze_metrics(study_id: int, db: SessionDep, _: CurrentExperimenter) -> dict:
    """Paired tests between the conditions on each episode metric, per layout, with settings."""
    # the metrics: relative path length, minimum human distance, path area
    from server.services.analysis import analyze_episode_metrics

    return analyze_episode_metrics(db, study_id=study_id)
