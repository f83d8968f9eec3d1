"""A participant's evaluation session in the dashboard: prepare it (approve one policy per
layout), open it, and follow it: episodes per condition watched and rated, and the answers.

(decision) Blinded until the participant has finished: before the final questionnaire is
answered, the dashboard names each condition only by the label the participant sees
("Robot A".."C"), here and in the participant's answers table, and shows an episode as
"stored" without its outcome (a policy that collides everywhere would name itself), so the
experimenter who supervises the appointment cannot steer it. Afterwards the approach behind
each label and every outcome show.
The REST API keeps the experimenter's unblinded view (analysis and exports need it).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Annotated

from fastapi import APIRouter, Form, Request
from fastapi.responses import HTMLResponse, Response
from sqlalchemy import func, select
from sqlalchemy.orm import Session

from server.dashboard import overview
from server.dashboard.auth import MemberDep, access
from server.dashboard.render import page
from server.deps import SessionDep, SettingsDep
from server.errors import AppError
from server.models import JobStatus, Participant, Policy, SurveyResponse, TrainingJob
from server.models.evaluation import (
    Evaluation,
    EvaluationEpisode,
    EvaluationRating,
    EvaluationRatingResponse,
    EvaluationView,
)
from server.services import evaluation, participants
from server.services.evaluation import PLAYBACK_SPEED_MAX
from server.services.study_plan import chosen_layouts
from server.worker import enqueue_evaluation
from study.questionnaires import EVALUATION, PERSONALISATION_IMPORTANCE
from study.statistics import LABELS as APPROACH

router = APIRouter(include_in_schema=False)


@dataclass
class ConditionView:
    position: int
    label: str  # "Robot A".. as the participant sees it
    approach: str | None  # None while blinded
    episodes: list[dict] = field(default_factory=list)
    answers: dict[str, int] = field(default_factory=dict)  # Q1-Q3, once rated


def blinded(ev: Evaluation | None) -> bool:
    return ev is None or ev.finished_at is None


def condition_names(ev: Evaluation | None) -> dict[str, str]:
    """condition -> how the dashboard names it now (the label while blinded)."""
    if ev is None:
        return {}
    if blinded(ev):
        return dict(ev.labels)
    return {c: f"{lab} ({APPROACH.get(c, c)})" for c, lab in ev.labels.items()}


def candidates(db: Session, participant: Participant) -> dict[str, list[tuple[Policy, str]]]:
    """Per layout of the study (what an evaluation prepared now shows), the participant's
    policies whose job succeeded (newest first), each with its job's preset."""
    out: dict[str, list[tuple[Policy, str]]] = {
        lay: [] for lay in chosen_layouts(db, study_id=participant.study_id)}
    for pol, preset in db.execute(
            select(Policy, TrainingJob.preset).join(TrainingJob, Policy.job_id == TrainingJob.id)
            .where(Policy.participant_id == participant.id,
                   TrainingJob.status == JobStatus.SUCCEEDED)
            .order_by(Policy.created_at.desc(), Policy.id.desc())):
        if pol.layout in out:
            out[pol.layout].append((pol, preset))
    return out


def section_ctx(db: Session, viewer, participant: Participant, **extra) -> dict:
    ev = evaluation.get_evaluation(db, participant)
    layouts = chosen_layouts(db, study_id=participant.study_id)
    ctx = {"viewer": viewer, "p": participant, "ev": ev, "speed_max": PLAYBACK_SPEED_MAX,
           "layouts": list(layouts), "blinded": blinded(ev), **extra}
    if ev is None or ev.status == "failed":
        cands = candidates(db, participant)
        ctx["candidates"] = cands
        ctx["defaults"] = {lay: getattr(evaluation.default_policy(db, participant, lay), "id",
                                        None) for lay in layouts}
        ctx["can_prepare"] = all(cands[lay] for lay in layouts)
    if ev is None:
        return ctx
    plan = evaluation.plan_of(ev)
    names = condition_names(ev)
    stored = {(e.condition, e.layout, e.scenario): e for e in db.scalars(
        select(EvaluationEpisode).where(EvaluationEpisode.evaluation_id == ev.id))}
    views = dict(db.execute(select(EvaluationView.episode_id, func.count())
                            .where(EvaluationView.evaluation_id == ev.id)
                            .group_by(EvaluationView.episode_id)).all())
    answers: dict[str | None, dict[str, int]] = {}
    for cond, item, score in db.execute(
            select(EvaluationRating.condition, SurveyResponse.item, SurveyResponse.score)
            .join(EvaluationRatingResponse, EvaluationRatingResponse.rating_id ==
                  EvaluationRating.id)
            .join(SurveyResponse, SurveyResponse.id == EvaluationRatingResponse.response_id)
            .where(EvaluationRating.evaluation_id == ev.id).order_by(SurveyResponse.item)):
        answers.setdefault(cond, {})[item] = score
    conds = []
    for pos, cond in enumerate(ev.order, start=1):
        cv = ConditionView(pos, ev.labels[cond], None if blinded(ev) else APPROACH.get(cond, cond),
                           answers=answers.get(cond, {}))
        for step in plan.episodes_of(cond):
            e = stored.get((cond, step.layout, step.scenario))
            cv.episodes.append({"layout": step.layout, "scenario": step.scenario,
                                "outcome": e.outcome if e else None,
                                "steps": e.steps if e else None,
                                "views": views.get(e.id, 0) if e else 0})
        conds.append(cv)
    cell = overview.EvalCell(ev.status, ev.opened_at is not None, ev.finished_at is not None,
                             len(plan.episodes), error=ev.error)
    cell.watched = sum(1 for n in views.values() if n)
    cell.rated = sum(len(c.episodes) for c in conds if c.answers)
    approved = {lay: db.get(Policy, pid) for lay, pid in ev.policy_ids.items()}
    ctx.update(conditions=conds, cell=cell, names=names, stored=len(stored),
               approved=approved, final=answers.get(None, {}),
               items={i.id: i.text for i in EVALUATION.items},
               final_items={i.id: i.text for i in PERSONALISATION_IMPORTANCE.items})
    return ctx


def _respond(request: Request, db: Session, viewer, p: Participant, back: str,
             error: str | None = None) -> Response:
    status = 200 if error is None else 422
    if back == "grid":  # the study overview's grid asked: it gets its grid back
        from server.dashboard.studies import _grid_ctx
        ctx = _grid_ctx(db, viewer, p.study_id, errors=[error] if error else [])
        return page(request, "_grid.html", status_code=status, **ctx)
    return page(request, "_evaluation.html", status_code=status,
                **section_ctx(db, viewer, p, error=error))


@router.get("/participants/{participant_id}/evaluation", response_class=HTMLResponse)
@access("member")
def evaluation_section(request: Request, participant_id: int, viewer: MemberDep,
                       db: SessionDep) -> Response:
    """The evaluation section alone, polled while its episodes are computed or the session
    runs (not audited: the page view was)."""
    p = participants.get_participant(db, participant_id)
    return page(request, "_evaluation.html", **section_ctx(db, viewer, p))


@router.post("/participants/{participant_id}/evaluation/prepare", response_class=HTMLResponse)
@access("member")
async def prepare(request: Request, participant_id: int, viewer: MemberDep, db: SessionDep,
                  settings: SettingsDep) -> Response:
    """Approve one policy per layout (a layout left at "newest" gets the newest that succeeded
    at the study's preset) and queue the episodes, as ``POST .../evaluation`` does."""
    form = await request.form()
    p = participants.get_participant(db, participant_id)
    back = str(form.get("back", ""))
    chosen = {lay: str(form.get(f"policy_{lay}", "")).strip()
              for lay in chosen_layouts(db, study_id=p.study_id)}
    speed = str(form.get("playback_speed", "")).strip() or "1"
    try:
        bad = [lay for lay, v in chosen.items() if v and not v.isdigit()]
        if bad:
            return _respond(request, db, viewer, p, back,
                            f"policy_ids.{bad[0]}: choose one of the listed policies")
        try:
            playback = float(speed)
        except ValueError:
            return _respond(request, db, viewer, p, back,
                            f"playback_speed: a number > 0 and <= {PLAYBACK_SPEED_MAX}")
        ev = evaluation.prepare(db, settings, participant=p, playback_speed=playback,
                                policy_ids={lay: int(v) for lay, v in chosen.items() if v},
                                actor=viewer.actor)
    except AppError as err:
        db.rollback()
        return _respond(request, db, viewer, p, back, err.message)
    enqueue_evaluation(settings, ev.id)  # after the commit
    return _respond(request, db, viewer, p, back)


@router.post("/participants/{participant_id}/evaluation/open", response_class=HTMLResponse)
@access("member")
def open_session(request: Request, participant_id: int, viewer: MemberDep, db: SessionDep,
                 back: Annotated[str, Form()] = "",
                 playback_speed: Annotated[str, Form()] = "") -> Response:
    """Open the prepared session: the participant's invite link leads to it from now on."""
    p = participants.get_participant(db, participant_id)
    try:
        speed = float(playback_speed) if playback_speed.strip() else None
    except ValueError:
        return _respond(request, db, viewer, p, back,
                        f"playback_speed: a number > 0 and <= {PLAYBACK_SPEED_MAX}")
    try:
        evaluation.open_evaluation(db, participant=p, actor=viewer.actor, playback_speed=speed)
    except AppError as err:
        db.rollback()
        return _respond(request, db, viewer, p, back, err.message)
    return _respond(request, db, viewer, p, back)
