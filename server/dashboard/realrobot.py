"""A participant's real-robot run (seed paper, "Real-World Experiment"): the experimenter marks
it done and enters the participant's real-robot questionnaire answers on their behalf
(the participant answers on paper or aloud in the room: the robot's session has no screen).
Both are audited with the experimenter as the actor."""

from __future__ import annotations

from fastapi import APIRouter, Request
from fastapi.responses import HTMLResponse, Response
from sqlalchemy import select
from sqlalchemy.orm import Session

from server.dashboard.auth import MemberDep, access
from server.dashboard.render import page
from server.deps import SessionDep
from server.errors import AppError, Conflict, Invalid
from server.models import (
    Experimenter,
    Participant,
    Policy,
    SessionKind,
    SurveyResponse,
    utcnow,
)
from server.models.dashboard_realrobot import RealRobotRun
from server.services import evaluation, participants, sessions
from server.services.audit import audit
from study.questionnaires import ANCHORS, LIKERT, REAL_ROBOT

router = APIRouter(include_in_schema=False)


def run_of(db: Session, participant: Participant) -> RealRobotRun | None:
    return db.scalar(select(RealRobotRun).where(RealRobotRun.participant_id == participant.id))


def section_ctx(db: Session, viewer, participant: Participant, **extra) -> dict:
    answers = {r.item: r.score for r in db.scalars(select(SurveyResponse).where(
        SurveyResponse.participant_id == participant.id,
        SurveyResponse.questionnaire == REAL_ROBOT.id).order_by(SurveyResponse.id))}
    policies = list(db.scalars(select(Policy).where(Policy.participant_id == participant.id)
                               .order_by(Policy.id.desc())))
    run = run_of(db, participant)
    return {"viewer": viewer, "p": participant, "run": run, "answers": answers,
            "who": _names(db, run), "policies": policies, "q": REAL_ROBOT,
            "scale": list(zip(LIKERT, ANCHORS, strict=True)), "values": {}, **extra}


def _names(db: Session, run: RealRobotRun | None) -> dict[str, str]:
    """The run's actors ("experimenter:3") by account name, for the page."""
    out = {}
    for actor in (run.marked_by, run.answers_entered_by) if run else ():
        kind, _, num = (actor or "").partition(":")
        exp = db.get(Experimenter, int(num)) if kind == "experimenter" and num.isdigit() else None
        if actor:
            out[actor] = exp.username if exp else actor
    return out


def mark_done(db: Session, *, participant: Participant, policy_id: int | None,
              actor: str) -> RealRobotRun:
    """Record the run as an ended ``real_robot`` session and its :class:`RealRobotRun`."""
    if run_of(db, participant) is not None:
        raise Conflict(f"{participant.code}'s real-robot run is marked done already")
    if policy_id is not None:
        pol = db.get(Policy, policy_id)
        if pol is None or pol.participant_id != participant.id:
            raise Invalid(f"policy: policy {policy_id} is not one of {participant.code}'s")
    s = sessions.start_session(db, participant=participant, kind=SessionKind.REAL_ROBOT)
    s.ended_at = utcnow()  # (decision) recorded after the run: started and ended at once
    run = RealRobotRun(participant_id=participant.id, session_id=s.id, policy_id=policy_id,
                       marked_by=actor)
    db.add(run)
    db.flush()
    audit(db, actor=actor, action="real_robot.done", record_type="real_robot_run",
          record_id=run.id, detail={"session_id": s.id, "policy_id": policy_id})
    db.commit()
    return run


def _respond(request: Request, db: Session, viewer, p: Participant, error: str | None = None,
             **extra) -> Response:
    return page(request, "_realrobot.html", status_code=200 if error is None else 422,
                **section_ctx(db, viewer, p, error=error, **extra))


@router.post("/participants/{participant_id}/real-robot/done", response_class=HTMLResponse)
@access("member")
async def done(request: Request, participant_id: int, viewer: MemberDep,
               db: SessionDep) -> Response:
    p = participants.get_participant(db, participant_id)
    raw = str((await request.form()).get("policy_id", "")).strip()
    try:
        if raw and not raw.isdigit():
            raise Invalid("policy: choose one of the listed policies")
        mark_done(db, participant=p, policy_id=int(raw) if raw else None, actor=viewer.actor)
    except AppError as err:
        db.rollback()
        return _respond(request, db, viewer, p, err.message)
    return _respond(request, db, viewer, p)


@router.post("/participants/{participant_id}/real-robot/answers", response_class=HTMLResponse)
@access("member")
async def answers(request: Request, participant_id: int, viewer: MemberDep,
                  db: SessionDep) -> Response:
    """The participant's real-robot answers, entered by the experimenter (the actor audited)."""
    p = participants.get_participant(db, participant_id)
    form = await request.form()
    typed = {i.id: str(form.get(i.id, "")).strip() for i in REAL_ROBOT.items}
    run = run_of(db, p)
    try:
        if run is None:
            raise Conflict(f"mark {p.code}'s real-robot run done first")
        if run.answers_entered_at is not None:
            raise Conflict(f"{p.code}'s real-robot answers are entered already")
        given = {k: int(v) if v.isdigit() else v for k, v in typed.items() if v}
        # the questionnaire's own check words what is missing or out of range
        evaluation.record_real_robot(db, participant=p, answers=given, actor=viewer.actor,
                                     session_id=run.session_id)
        run.answers_entered_by, run.answers_entered_at = viewer.actor, utcnow()
        db.commit()
    except AppError as err:
        db.rollback()
        return _respond(request, db, viewer, p, err.message, values=typed)
    return _respond(request, db, viewer, p)
