"""The dashboard's read model: a study's participant × stage grid, in a handful of queries.

Nothing here loads a demonstration's blob or stroke: the grid counts kept demos per layout and
scenario with one grouped query, and reads only the job and policy columns it shows, so the
overview of 24 participants with 48 jobs stays fast (``navstudy bench dashboard``).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from datetime import datetime

from sqlalchemy import func, select
from sqlalchemy.orm import Session

from server.models import (
    Demonstration,
    JobStatus,
    Participant,
    Policy,
    SessionKind,
    Study,
    StudySession,
    SurveyResponse,
    TrainingJob,
    utcnow,
)
from server.models.evaluation import Evaluation, EvaluationRating, EvaluationView
from server.models.withdrawal import Withdrawal
from server.services.study_plan import chosen_layouts
from sim.layout import get_layout
from study.protocol import EVALUATION_LAYOUTS, EvaluationPlan, study_layouts

GREEN_DEMO, GREEN_RANDOM, AMBER = 1.0, 0.95, 0.85  # the fidelity badge thresholds


def fidelity_badge(fidelity: dict | None) -> str | None:
    """green: every demo start and ≥ 95 % of random starts succeed; amber: both ≥ 85 %; red."""
    if not fidelity:
        return None
    demo = fidelity.get("success_demo_starts")
    rand = fidelity.get("success_random_starts")
    if demo is None or rand is None:
        return None
    if demo >= GREEN_DEMO and rand >= GREEN_RANDOM:
        return "green"
    if demo >= AMBER and rand >= AMBER:
        return "amber"
    return "red"


@dataclass
class JobCell:
    id: int
    status: str
    epoch: int
    total: int
    error: str | None
    started_at: datetime | None
    policy_id: int | None = None
    badge: str | None = None
    fidelity: dict | None = None

    @property
    def eta_s(self) -> float | None:
        """Seconds left at the mean epoch time so far (None before the first epoch)."""
        if self.status != "running" or not self.started_at or self.epoch <= 0:
            return None
        elapsed = (utcnow() - self.started_at).total_seconds()
        return max(0.0, elapsed / self.epoch * (self.total - self.epoch))


@dataclass
class EvalCell:
    """A prepared evaluation's state: episodes watched and rated of all it shows."""

    status: str
    opened: bool
    finished: bool
    total: int  # episodes in the plan (conditions x layouts x scenarios)
    watched: int = 0  # distinct episodes shown at least once
    rated: int = 0  # episodes whose condition has been rated
    error: str | None = None


@dataclass
class Row:
    id: int
    code: str
    consent: bool
    demos: dict[str, tuple[int, int]] = field(default_factory=dict)  # layout: (kept, needed)
    demo_questionnaire: bool = False
    jobs: dict[str, JobCell] = field(default_factory=dict)  # the newest job per layout
    real_robot: bool = False
    evaluation: EvalCell | None = None
    trained: set[str] = field(default_factory=set)  # layouts with a policy at the study preset
    evaluates: tuple[str, ...] = EVALUATION_LAYOUTS  # the study's layouts: what it evaluates

    @property
    def can_prepare(self) -> bool:
        """A policy in every evaluation layout, and no evaluation (or a failed one) yet."""
        return set(self.evaluates) <= self.trained and (
            self.evaluation is None or self.evaluation.status == "failed")

    def ready(self, layout: str) -> bool:
        kept, needed = self.demos.get(layout, (0, 1))
        return kept >= needed


def needed_per_layout(study: Study, layout: str) -> int:
    """Kept demos a participant gives in a layout: demos per scenario × its scenarios."""
    return study.demos_per_scenario * len(get_layout(layout).scenarios)


def grid(db: Session, study: Study, *, participant_id: int | None = None) -> tuple[list[str],
                                                                               list[Row]]:
    """The layouts and one row per participant (or only ``participant_id``'s)."""
    layouts = list(chosen_layouts(db, study_id=study.id))  # the scene's and the evaluation's
    pq = select(Participant.id, Participant.code, Participant.consent_at).where(
        Participant.study_id == study.id).order_by(Participant.id)
    if participant_id is not None:
        pq = pq.where(Participant.id == participant_id)
    rows = {pid: Row(pid, code, consent is not None, evaluates=tuple(layouts))
            for pid, code, consent in db.execute(pq)}
    if not rows:
        return layouts, []
    ids = list(rows)
    per_scenario = {lay: study.demos_per_scenario for lay in layouts}
    counts: dict[tuple[int, str], int] = {}
    for pid, lay, _scn, n in db.execute(
            select(Demonstration.participant_id, Demonstration.layout, Demonstration.scenario,
                   func.count()).where(Demonstration.participant_id.in_(ids),
                                       Demonstration.kept.is_(True))
            .group_by(Demonstration.participant_id, Demonstration.layout,
                      Demonstration.scenario)):
        # a scenario counts up to its quota: 9 demos of one scenario do not complete a layout
        counts[pid, lay] = counts.get((pid, lay), 0) + min(n, per_scenario.get(lay, n))
    for row in rows.values():
        row.demos = {lay: (counts.get((row.id, lay), 0), needed_per_layout(study, lay))
                     for lay in layouts}
    for (pid,) in db.execute(select(SurveyResponse.participant_id).where(
            SurveyResponse.participant_id.in_(ids),
            SurveyResponse.questionnaire == "demo_interface").distinct()):
        rows[pid].demo_questionnaire = True
    for (pid,) in db.execute(select(StudySession.participant_id).where(
            StudySession.participant_id.in_(ids), StudySession.kind == SessionKind.REAL_ROBOT,
            StudySession.ended_at.is_not(None)).distinct()):
        rows[pid].real_robot = True
    _evaluations(db, rows, ids)
    jobs = db.execute(select(TrainingJob.id, TrainingJob.participant_id, TrainingJob.layout,
                             TrainingJob.status, TrainingJob.epoch, TrainingJob.total_epochs,
                             TrainingJob.error, TrainingJob.started_at)
                      .where(TrainingJob.participant_id.in_(ids)).order_by(TrainingJob.id))
    cells: dict[int, JobCell] = {}
    for jid, pid, lay, status, epoch, total, error, started in jobs:
        cell = JobCell(jid, status, epoch, total, error, started)
        rows[pid].jobs[lay] = cell  # ordered by id: the newest job of a layout wins
        cells[jid] = cell
    if cells:
        for pol_id, job_id, fid in db.execute(select(Policy.id, Policy.job_id, Policy.fidelity)
                                              .where(Policy.job_id.in_(list(cells)))):
            c = cells[job_id]
            c.policy_id, c.fidelity, c.badge = pol_id, fid, fidelity_badge(fid)
    for pid, lay in db.execute(
            select(Policy.participant_id, Policy.layout).join(
                TrainingJob, Policy.job_id == TrainingJob.id).where(
                Policy.participant_id.in_(ids), TrainingJob.status == JobStatus.SUCCEEDED,
                TrainingJob.preset == study.training_preset).distinct()):
        rows[pid].trained.add(lay)  # what evaluation.default_policy would approve
    return layouts, list(rows.values())


def _evaluations(db: Session, rows: dict[int, Row], ids: list[int]) -> None:
    by_ev: dict[int, EvalCell] = {}
    for ev_id, pid, status, order, policies, opened, finished, error in db.execute(
            select(Evaluation.id, Evaluation.participant_id, Evaluation.status, Evaluation.order,
                   Evaluation.policy_ids, Evaluation.opened_at, Evaluation.finished_at,
                   Evaluation.error)
            .where(Evaluation.participant_id.in_(ids))):
        # the layouts it shows: its approved policies' (as services.evaluation.plan_of)
        total = len(EvaluationPlan(tuple(order), study_layouts(policies)).episodes)
        cell = EvalCell(status, opened is not None, finished is not None, total, error=error)
        rows[pid].evaluation = by_ev[ev_id] = cell
    if not by_ev:
        return
    for ev_id, n in db.execute(
            select(EvaluationView.evaluation_id, func.count(EvaluationView.episode_id.distinct()))
            .where(EvaluationView.evaluation_id.in_(list(by_ev)))
            .group_by(EvaluationView.evaluation_id)):
        by_ev[ev_id].watched = n
    for ev_id, rated in db.execute(select(EvaluationRating.evaluation_id,
                                          EvaluationRating.episodes_rated)
                                   .where(EvaluationRating.evaluation_id.in_(list(by_ev)))):
        by_ev[ev_id].rated += len(rated or [])


def ready_to_train(rows: list[Row], layouts: list[str]) -> list[tuple[int, str]]:
    """(participant, layout) whose kept demos are complete and that have no job yet (a failed
    or cancelled job is retried by hand, with its error in view)."""
    return [(row.id, lay) for row in rows for lay in layouts
            if row.ready(lay) and lay not in row.jobs]


def withdrawn_count(db: Session, study_id: int) -> int:
    """How many of the study's participants withdrew (their rows are gone; a record stays)."""
    return db.scalar(select(func.count()).select_from(Withdrawal).where(
        Withdrawal.study_id == study_id)) or 0
