"""The evaluation session (seed paper, "User Study", the second appointment): order, preparation,
stored episodes, opening, progress and ratings.

1. :func:`set_condition_order`: a study's design (``fixed`` or ``counterbalanced``), only while
   none of its evaluations is prepared.
2. :func:`prepare`: approve one policy per layout (default: :func:`default_policy`), draw the
   order (:func:`study.conditions.condition_order` at the participant's enrolment rank) and the
   labels, record them, commit; the caller then enqueues :func:`compute_episodes` (the queue
   task), which stores every episode with its provenance.
3. :func:`open_evaluation`: the experimenter opens the prepared session (a supervised
   appointment); until then the invite link says the next appointment is pending.
4. In the scene: :func:`start_session`, :func:`record_view`, :func:`advance` and
   :func:`submit_rating` move the participant's ``cursor`` through the plan
   (:class:`study.protocol.EvaluationPlan`); each commits before the scene moves on.

Policies are loaded only through :func:`load_policy`.
"""

from __future__ import annotations

import hashlib
import logging
import secrets
from dataclasses import asdict
from pathlib import Path
from typing import Any

from sqlalchemy import delete, func, select
from sqlalchemy.orm import Session, object_session

from server.db import session_scope
from server.errors import Conflict, Invalid, NotFound
from server.models import JobStatus, Participant, Policy, Study, SurveyResponse, TrainingJob, utcnow
from server.models.evaluation import (
    Evaluation,
    EvaluationEpisode,
    EvaluationRating,
    EvaluationRatingResponse,
    EvaluationStatus,
    EvaluationView,
)
from server.services import sessions
from server.services.audit import audit
from server.services.study_plan import asks, chosen_layouts
from server.settings import Settings
from sim.layout import layout_hash
from study.conditions import LABELS, Condition, condition_order, parse_order_design
from study.protocol import EvaluationPlan, EvaluationStep, study_layouts
from study.questionnaires import (
    EVALUATION,
    PERSONALISATION_IMPORTANCE,
    REAL_ROBOT,
    AnswerError,
    validate_answers,
)

log = logging.getLogger(__name__)

EPISODE_SEED = 0  # the episodes are deterministic (fixed scenario, noiseless controllers)
PLAYBACK_SPEED_MAX = 50.0  # faster than this shows nothing a test needs


# -- the study's order design ------------------------------------------------------------------
def set_condition_order(db: Session, *, study: Study, design: str, actor: str) -> Study:
    """Set ``study``'s order design; a 409 once any of its evaluations is prepared (their
    orders were drawn under the old design and never change)."""
    try:
        design = parse_order_design(design)
    except ValueError as err:
        raise Invalid(f"condition_order: {err}") from None
    prepared = db.scalar(select(func.count()).select_from(Evaluation).join(Participant).where(
        Participant.study_id == study.id))
    if prepared and design != study.condition_order:
        raise Conflict(f"study {study.id} has {prepared} prepared evaluation(s); its condition "
                       f"order stays {study.condition_order!r}")
    study.condition_order = design
    audit(db, actor=actor, action="study.condition_order", record_type="study",
          record_id=study.id, detail={"condition_order": str(design)})
    db.commit()
    return study


def enrolment_rank(db: Session, participant: Participant) -> int:
    """How many of the study's participants enrolled before this one (ids are never reused).

    (decision) Withdrawn participants are deleted, so a withdrawal before a later participant's
    preparation moves that participant one rank up: the orders stay balanced over the
    participants who remain. A prepared order never changes.
    """
    return db.scalar(select(func.count()).select_from(Participant).where(
        Participant.study_id == participant.study_id, Participant.id < participant.id))


# -- policies ------------------------------------------------------------------------------------
def load_policy(settings: Settings, policy: Policy):
    """The one place the evaluation loads a policy: its controller (``(N, D) -> (N, 2)``).

    Raises:
        Conflict: the policy's files are gone or unreadable.
    """
    from trainer.artifacts import load_run  # torch only when a policy is run

    try:
        controller, _ = load_run(policy_path(settings, policy))
    except (FileNotFoundError, ValueError, RuntimeError) as err:
        raise Conflict(f"policy {policy.id} has no loadable exported policy: {err}") from None
    return controller


def policy_path(settings: Settings, policy: Policy) -> Path:
    return settings.data_dir / policy.directory


def _sha256(path: Path) -> str | None:
    if not path.exists():
        return None
    with path.open("rb") as f:
        return hashlib.file_digest(f, "sha256").hexdigest()


def policy_provenance(settings: Settings, policy: Policy) -> dict[str, Any]:
    from trainer.rundir import RunFile

    root = policy_path(settings, policy)
    return {"kind": "policy", "policy_id": policy.id, "layout": policy.layout,
            "checkpoint_sha256": _sha256(root / RunFile.CHECKPOINT),
            "policy_file_sha256": _sha256(root / RunFile.TORCHSCRIPT),
            "demo_set_hash": policy.demo_set_hash, "seed": policy.seed,
            "code_version": policy.code_version}


def default_policy(db: Session, participant: Participant, layout: str) -> Policy | None:
    """The participant's newest policy in ``layout`` whose job succeeded at the study's preset."""
    return db.scalar(
        select(Policy).join(TrainingJob, Policy.job_id == TrainingJob.id).where(
            Policy.participant_id == participant.id, Policy.layout == layout,
            TrainingJob.status == JobStatus.SUCCEEDED,
            TrainingJob.preset == participant.study.training_preset)
        .order_by(Policy.created_at.desc(), Policy.id.desc()).limit(1))


def _approved(db: Session, settings: Settings, participant: Participant,
              policy_ids: dict[str, int]) -> dict[str, int]:
    # The evaluation shows the study's layouts; the approved policies' keys record them
    # (:func:`plan_of` reads them back), so no other column is needed.
    layouts = chosen_layouts(db, study_id=participant.study_id)
    unknown = sorted(set(policy_ids) - set(layouts))
    if unknown:
        raise Invalid(f"policy_ids: unknown layout(s) {', '.join(unknown)}; the evaluation "
                      f"shows {', '.join(layouts)}")
    out = {}
    # the named policies first: a wrong id is reported before a missing default
    for layout in sorted(layouts, key=lambda name: name not in policy_ids):
        if layout in policy_ids:
            policy = db.get(Policy, policy_ids[layout])
            if policy is None or policy.participant_id != participant.id:
                raise NotFound(f"policy_ids.{layout}: policy {policy_ids[layout]} is not one of "
                               f"participant {participant.code}'s")
            if policy.layout != layout:
                raise Invalid(f"policy_ids.{layout}: policy {policy.id} was trained in layout "
                              f"{policy.layout!r}")
        else:
            policy = default_policy(db, participant, layout)
            if policy is None:
                raise Conflict(
                    f"participant {participant.code} has no policy yet in layout {layout!r} "
                    f"(none of their training jobs there succeeded at the study's preset "
                    f"{participant.study.training_preset!r}); the evaluation can be prepared "
                    f"once it is trained, or name a policy in policy_ids")
        load_policy(settings, policy)  # a 409 now, not a failed task later
        out[layout] = policy.id
    return {layout: out[layout] for layout in layouts}


# -- preparation and the queue task --------------------------------------------------------------
def get_evaluation(db: Session, participant: Participant) -> Evaluation | None:
    return db.scalar(select(Evaluation).where(Evaluation.participant_id == participant.id))


def prepare(db: Session, settings: Settings, *, participant: Participant,
            policy_ids: dict[str, int] | None = None, playback_speed: float = 1.0,
            actor: str) -> Evaluation:
    """Approve the policies, record the order and the labels, and commit; the caller enqueues
    :func:`compute_episodes` afterwards. A failed evaluation is prepared again with the same
    order and labels (and possibly other policies); any other one is a 409."""
    if not 0 < playback_speed <= PLAYBACK_SPEED_MAX:
        raise Invalid(f"playback_speed: must be > 0 and <= {PLAYBACK_SPEED_MAX}, got "
                      f"{playback_speed}")
    ev = get_evaluation(db, participant)
    if ev is not None and ev.status != EvaluationStatus.FAILED:
        raise Conflict(f"participant {participant.code}'s evaluation is already prepared "
                       f"({ev.status}); its order never changes")
    approved = _approved(db, settings, participant, policy_ids or {})
    if ev is None:
        study = participant.study
        rank = enrolment_rank(db, participant)
        order = [str(c) for c in condition_order(study.condition_order, rank)]
        shuffled = list(LABELS)
        secrets.SystemRandom().shuffle(shuffled)
        # (decision) Labels are a random permutation per participant, independent of the order,
        # so participants who compare notes ("Robot A was best") learn nothing of the approach.
        ev = Evaluation(participant_id=participant.id, design=study.condition_order, rank=rank,
                        order=order, labels=dict(zip(order, shuffled, strict=True)),
                        policy_ids=approved, playback_speed=playback_speed, prepared_by=actor)
        db.add(ev)
    else:
        db.execute(delete(EvaluationEpisode).where(EvaluationEpisode.evaluation_id == ev.id))
        ev.policy_ids, ev.playback_speed, ev.error = approved, playback_speed, None
        ev.status, ev.prepared_by, ev.prepared_at = EvaluationStatus.COMPUTING, actor, utcnow()
    db.flush()
    audit(db, actor=actor, action="evaluation.prepare", record_type="evaluation",
          record_id=ev.id, detail={"policy_ids": approved, "design": ev.design})
    db.commit()
    return ev


def plan_of(ev: Evaluation, db: Session | None = None) -> EvaluationPlan:
    """The evaluation's plan: its order, its approved policies' layouts, and the
    questionnaires its study asks. (decision) Those are read from the study's options, not
    recorded at preparation: the options are set when the study is created."""
    db = db if db is not None else object_session(ev)
    assert db is not None, "plan_of needs the evaluation's session (its study's options)"
    study_id = db.scalar(select(Participant.study_id).where(Participant.id == ev.participant_id))
    return EvaluationPlan(tuple(ev.order), study_layouts(ev.policy_ids),
                          surveys=asks(db, study_id=study_id, questionnaire=EVALUATION.id),
                          final=asks(db, study_id=study_id,
                                     questionnaire=PERSONALISATION_IMPORTANCE.id))


def _controller(settings: Settings, db: Session, ev: Evaluation, condition: str, layout: str):
    from sim.planners import make_planner

    if condition == Condition.OWN_POLICY:
        policy = db.get(Policy, ev.policy_ids[layout])
        if policy is None:
            raise Conflict(f"approved policy {ev.policy_ids[layout]} no longer exists")
        return load_policy(settings, policy), policy_provenance(settings, policy)
    planner = make_planner(condition)
    return planner, {"kind": "planner", "name": condition, "params": asdict(planner.params)}


def compute_episodes(settings: Settings, evaluation_id: int) -> str:
    """The queue task's body: store every missing episode of the evaluation (one commit per
    episode, so a killed worker's rerun continues), then mark it ready. Returns the status."""
    from sim.planners.episode import run_episode

    url = settings.db_url
    with session_scope(url) as db:
        ev = db.get(Evaluation, evaluation_id)
        if ev is None:
            return "gone"  # withdrawn before the task ran
        steps = plan_of(ev, db).episodes
    cache: dict[tuple[str, str], tuple[Any, dict]] = {}
    try:
        for step in steps:
            with session_scope(url) as db:
                ev = db.get(Evaluation, evaluation_id)
                if ev is None:
                    return "gone"
                done = db.scalar(select(EvaluationEpisode.id).where(
                    EvaluationEpisode.evaluation_id == ev.id,
                    EvaluationEpisode.condition == step.condition,
                    EvaluationEpisode.layout == step.layout,
                    EvaluationEpisode.scenario == step.scenario))
                if done is not None:
                    continue
                key = (step.condition, step.layout)
                if key not in cache:
                    cache[key] = _controller(settings, db, ev, step.condition, step.layout)
            controller, provenance = cache[key]
            ep = run_episode(controller, step.layout, step.scenario, name=step.condition)
            with session_scope(url) as db:
                if db.get(Evaluation, evaluation_id) is None:
                    return "gone"
                db.add(EvaluationEpisode(
                    evaluation_id=evaluation_id, condition=step.condition, layout=step.layout,
                    scenario=step.scenario, controller=provenance,
                    layout_hash=layout_hash(step.layout), seed=EPISODE_SEED,
                    start=[ep["start"][k] for k in ("x", "y", "yaw")],
                    goal=[ep["goal"][k] for k in ("x", "y")],
                    human=[ep["human"][k] for k in ("x", "y", "yaw")], outcome=ep["outcome"],
                    steps=ep["steps"], trajectory=ep["trajectory"], metrics=ep["metrics"]))
        with session_scope(url) as db:
            ev = db.get(Evaluation, evaluation_id)
            if ev is None:
                return "gone"
            ev.status, ev.computed_at = EvaluationStatus.READY, utcnow()
            audit(db, actor="system", action="evaluation.computed", record_type="evaluation",
                  record_id=ev.id, detail={"episodes": len(steps)})
        return EvaluationStatus.READY
    except Exception as err:
        log.exception("evaluation %d: computing its episodes failed", evaluation_id)
        with session_scope(url) as db:
            ev = db.get(Evaluation, evaluation_id)
            if ev is not None:
                ev.status, ev.error = EvaluationStatus.FAILED, f"{type(err).__name__}: {err}"
        return EvaluationStatus.FAILED


# -- opening ---------------------------------------------------------------------------------
def require_evaluation(db: Session, participant: Participant) -> Evaluation:
    ev = get_evaluation(db, participant)
    if ev is None:
        raise Conflict(f"participant {participant.code}'s evaluation is not prepared yet: it "
                       f"needs their trained policies (one per layout); prepare it first")
    return ev


def open_evaluation(db: Session, *, participant: Participant, actor: str,
                    playback_speed: float | None = None) -> Evaluation:
    """Let the participant's invite link lead to the evaluation session (409 until ready)."""
    ev = require_evaluation(db, participant)
    if ev.status == EvaluationStatus.COMPUTING:
        raise Conflict(f"participant {participant.code}'s evaluation episodes are still being "
                       f"computed; open it when its status is ready")
    if ev.status == EvaluationStatus.FAILED:
        raise Conflict(f"computing participant {participant.code}'s evaluation episodes failed "
                       f"({ev.error}); prepare it again")
    if playback_speed is not None:
        if not 0 < playback_speed <= PLAYBACK_SPEED_MAX:
            raise Invalid(f"playback_speed: must be > 0 and <= {PLAYBACK_SPEED_MAX}")
        ev.playback_speed = playback_speed
    ev.opened_at = ev.opened_at or utcnow()
    audit(db, actor=actor, action="evaluation.open", record_type="evaluation",
          record_id=ev.id, detail={"playback_speed": ev.playback_speed})
    db.commit()
    return ev


def episodes(db: Session, ev: Evaluation) -> list[EvaluationEpisode]:
    return list(db.scalars(select(EvaluationEpisode).where(
        EvaluationEpisode.evaluation_id == ev.id).order_by(EvaluationEpisode.id)))


def episode_for(db: Session, ev: Evaluation, step: EvaluationStep) -> EvaluationEpisode:
    ep = db.scalar(select(EvaluationEpisode).where(
        EvaluationEpisode.evaluation_id == ev.id, EvaluationEpisode.condition == step.condition,
        EvaluationEpisode.layout == step.layout, EvaluationEpisode.scenario == step.scenario))
    if ep is None:
        raise NotFound(f"evaluation {ev.id} has no stored episode for this step")
    return ep


def public(ev: Evaluation, *, blinded: bool) -> dict[str, Any]:
    """The evaluation as the API shows it: the experimenter sees the order and the approach
    behind each label; a participant sees only how far they are."""
    total = len(plan_of(ev).steps)
    out: dict[str, Any] = {"status": ev.status, "opened": ev.opened_at is not None,
                           "steps_done": ev.cursor, "steps_total": total,
                           "finished": ev.finished_at is not None}
    if not blinded:
        out.update(id=ev.id, participant_id=ev.participant_id, design=ev.design, rank=ev.rank,
                   order=ev.order, labels=ev.labels, policy_ids=ev.policy_ids,
                   playback_speed=ev.playback_speed, error=ev.error,
                   prepared_by=ev.prepared_by, prepared_at=ev.prepared_at,
                   computed_at=ev.computed_at, opened_at=ev.opened_at,
                   finished_at=ev.finished_at, session_id=ev.session_id)
    return out


# -- the session (called by the scene) ------------------------------------------------------------
def start_session(db: Session, *, ev: Evaluation) -> int:
    """The evaluation's study session: the open one, or a new one (a reload keeps it)."""
    participant = db.get(Participant, ev.participant_id)
    if ev.session_id is not None:
        s = sessions.get_session(db, ev.session_id, participant=participant)
        if s.ended_at is None:
            return s.id
    s = sessions.start_session(db, participant=participant, kind="evaluation")
    ev.session_id = s.id
    db.commit()
    return s.id


def record_view(db: Session, *, ev: Evaluation, episode: EvaluationEpisode, view: str) -> None:
    db.add(EvaluationView(evaluation_id=ev.id, episode_id=episode.id, session_id=ev.session_id,
                          view=view))
    db.commit()


def advance(db: Session, *, ev: Evaluation, at: int) -> int:
    """Past episode step ``at`` (committed). A second tab's stale click changes nothing. Past
    the last step (a study that asks no questionnaire in it) the session is finished."""
    steps = plan_of(ev, db).steps
    step = steps[at] if at < len(steps) else None
    if ev.cursor == at and step is not None and step.kind == "episode":
        ev.cursor = at + 1
        if ev.cursor == len(steps):
            _finish(db, ev)
        db.commit()
    return ev.cursor


def _finish(db: Session, ev: Evaluation) -> None:
    ev.finished_at = utcnow()
    if ev.session_id is not None:
        sessions.end_session(db, participant=db.get(Participant, ev.participant_id),
                             session_id=ev.session_id)


def submit_rating(db: Session, *, ev: Evaluation, at: int, answers: dict[str, int],
                  actor: str | None = None) -> EvaluationRating:
    """Store the answers of survey step ``at`` (a condition's Q1-Q3, or the final
    questionnaire) with the rating's context, and move past it, in one commit."""
    plan = plan_of(ev, db)
    if ev.cursor != at or at >= len(plan.steps) or plan.steps[at].kind == "episode":
        raise Conflict("these answers are not the ones the session asks for now (answered in "
                       "another tab?); reload the page")
    step = plan.steps[at]
    q = EVALUATION if step.kind == "survey" else PERSONALISATION_IMPORTANCE
    try:
        validate_answers(q.id, answers, step.condition)
    except AnswerError as err:
        raise Invalid(str(err)) from None
    rated = []
    shown_at = None
    if step.kind == "survey":
        rated = [episode_for(db, ev, s).id for s in plan.episodes_of(step.condition)]
        shown_at = db.scalar(select(func.min(EvaluationView.started_at)).where(
            EvaluationView.episode_id.in_(rated)))
    responses = [SurveyResponse(participant_id=ev.participant_id, session_id=ev.session_id,
                                questionnaire=q.id, condition=step.condition, item=item,
                                score=score) for item, score in answers.items()]
    db.add_all(responses)
    rating = EvaluationRating(
        evaluation_id=ev.id, participant_id=ev.participant_id, session_id=ev.session_id,
        questionnaire=q.id, condition=step.condition, position=step.position,
        label=ev.labels.get(step.condition) if step.condition else None,
        episodes_rated=rated, shown_at=shown_at)
    db.add(rating)
    db.flush()
    db.add_all([EvaluationRatingResponse(rating_id=rating.id, response_id=r.id)
                for r in responses])
    ev.cursor = at + 1
    if ev.cursor == len(plan.steps):
        _finish(db, ev)
    audit(db, actor=actor or f"participant:{ev.participant_id}", action="evaluation.rate",
          record_type="evaluation_rating", record_id=rating.id,
          detail={"questionnaire": q.id, "position": step.position})
    db.commit()  # committed before the scene moves on
    return rating


def ratings(db: Session, ev: Evaluation) -> list[EvaluationRating]:
    return list(db.scalars(select(EvaluationRating).where(
        EvaluationRating.evaluation_id == ev.id).order_by(EvaluationRating.id)))


# -- the real robot (the paper's third part: only the own policy, in the room) ---------------------
def record_real_robot(db: Session, *, participant: Participant, answers: dict[str, int],
                      actor: str, session_id: int | None = None) -> list[SurveyResponse]:
    """A real-robot session with its questionnaire (about the own policy), in one commit;
    ``session_id``: the participant's real-robot session recorded already (the dashboard's
    "mark done") takes the answers instead of a new one."""
    try:
        validate_answers(REAL_ROBOT.id, answers, Condition.OWN_POLICY)
    except AnswerError as err:
        raise Invalid(str(err)) from None
    s = (sessions.get_session(db, session_id, participant=participant) if session_id is not None
         else sessions.start_session(db, participant=participant, kind="real_robot"))
    rows = [SurveyResponse(participant_id=participant.id, session_id=s.id,
                           questionnaire=REAL_ROBOT.id, condition=Condition.OWN_POLICY,
                           item=item, score=score) for item, score in answers.items()]
    db.add_all(rows)
    s.ended_at = utcnow()
    db.flush()
    audit(db, actor=actor, action="real_robot.survey", record_type="study_session",
          record_id=s.id, detail={"items": len(rows)})
    db.commit()
    return rows


# -- the per-episode navigation metrics, for the analysis and the exports -----------------------
EPISODE_COLUMNS = ("participant", "condition", "label_shown", "position", "layout", "scenario",
                   "outcome", "steps", "controller", "policy_id", "checkpoint_sha256",
                   "layout_hash", "seed")


def episode_rows(db: Session, *, study_id: int) -> list[dict[str, Any]]:
    """One row per stored evaluation episode of a study's (non-withdrawn) participants, with
    the condition unblinded, its label and position, the provenance and every metric."""
    q = (select(EvaluationEpisode, Evaluation, Participant.code)
         .join(Evaluation, Evaluation.id == EvaluationEpisode.evaluation_id)
         .join(Participant, Participant.id == Evaluation.participant_id)
         .where(Participant.study_id == study_id, Participant.withdrawn_at.is_(None))
         .order_by(Participant.id, EvaluationEpisode.id))
    rows = []
    for ep, ev, code in db.execute(q):
        c = ep.controller
        rows.append({"participant": code, "condition": ep.condition,
                     "label_shown": ev.labels.get(ep.condition),
                     "position": ev.order.index(ep.condition) + 1, "layout": ep.layout,
                     "scenario": ep.scenario, "outcome": ep.outcome, "steps": ep.steps,
                     "controller": c.get("name", c.get("kind")),
                     "policy_id": c.get("policy_id"),
                     "checkpoint_sha256": c.get("checkpoint_sha256"),
                     "layout_hash": ep.layout_hash, "seed": ep.seed, **ep.metrics})
    return rows
