"""Results (analysis with its settings, figures, exports), operations (queue, workers,
failures, audit log) and accounts (admins)."""

from __future__ import annotations

import json
from datetime import timedelta
from typing import Annotated

from fastapi import APIRouter, Form, Request
from fastapi.responses import HTMLResponse, PlainTextResponse, RedirectResponse, Response
from sqlalchemy import select

from server.dashboard.auth import AdminDep, MemberDep, UserDep, access
from server.dashboard.render import page
from server.deps import SessionDep, SettingsDep
from server.errors import AppError, Invalid
from server.models import AuditEvent, Experimenter, JobStatus, Participant, TrainingJob, utcnow
from server.services import analysis, exports, membership, studies
from server.services.audit import audit
from server.services.training import STALE_AFTER
from study.statistics import TestSettings
from study.tables import to_csv

router = APIRouter(include_in_schema=False)
EXPORTS = {"answers-long.csv": "text/csv", "answers-wide.csv": "text/csv",
           "demonstrations.csv": "text/csv", "evaluation-episodes.csv": "text/csv",
           "study.json": "application/json",
           "minari.zip": "application/zip"}


def _settings(family: str, zero_method: str) -> TestSettings:
    try:
        return TestSettings(family=family, zero_method=zero_method)
    except ValueError as err:
        raise Invalid(str(err)) from None


@router.get("/studies/{study_id}/results", response_class=HTMLResponse)
@access("member")
def results_page(request: Request, study_id: int, viewer: MemberDep, db: SessionDep,
                 family: str = "item", zero_method: str = "wilcox",
                 correction: str = "bonferroni", questionnaire: str = "evaluation") -> Response:
    study = studies.get_study(db, study_id)
    audit(db, actor=viewer.actor, action="view", record_type="study", record_id=study_id,
          detail={"page": "results"})
    db.commit()
    settings = _settings(family, zero_method)
    result, error = None, None
    if correction not in ("bonferroni", "holm"):
        error = f"correction: one of bonferroni, holm, got {correction!r}"
    else:
        try:
            result = analysis.analyze_study(db, study_id=study_id, questionnaire=questionnaire,
                                            settings=settings, correction=correction)
        except AppError as err:
            error = err.message
    return page(request, "results.html", viewer=viewer, study=study, result=result,
                error=error, figures=analysis.FIGURES, exports=list(EXPORTS),
                chosen={"family": family, "zero_method": zero_method,
                        "correction": correction, "questionnaire": questionnaire})


@router.get("/studies/{study_id}/figures/{name}")
@access("member")
def figure(study_id: int, name: str, viewer: MemberDep, db: SessionDep,
           format: str = "svg", family: str = "item",  # noqa: A002
           zero_method: str = "wilcox") -> Response:
    """A figure of ``study.figures`` (the CLI's), drawn on request as SVG or PNG."""
    body = analysis.figure(db, study_id=study_id, name=name, fmt=format,
                           settings=_settings(family, zero_method))
    return Response(body, media_type="image/svg+xml" if format == "svg" else "image/png")


@router.get("/studies/{study_id}/download/{name}")
@access("member")
def download(study_id: int, name: str, viewer: MemberDep, db: SessionDep,
             settings: SettingsDep) -> Response:
    if name not in EXPORTS:
        raise Invalid(f"export: one of {', '.join(EXPORTS)}, got {name!r}")
    audit(db, actor=viewer.actor, action="study.export", record_type="study",
          record_id=study_id, detail={"export": name})
    db.commit()
    disposition = {"Content-Disposition": f'attachment; filename="study_{study_id}_{name}"'}
    if name == "study.json":
        body = json.dumps(exports.export_json(db, study_id=study_id), default=str)
        return Response(body, media_type="application/json", headers=disposition)
    if name == "minari.zip":
        return Response(exports.minari_zip(db, study_id=study_id, settings=settings),
                        media_type="application/zip", headers=disposition)
    table = name.removesuffix(".csv")
    frame = exports.table(db, study_id=study_id, name=table)
    note = exports.table_note(table) if table == "answers-wide" else None
    return PlainTextResponse(to_csv(frame, note=note), media_type="text/csv",
                             headers=disposition)


@router.get("/operations", response_class=HTMLResponse)
@access("user")
def operations(request: Request, viewer: UserDep, db: SessionDep, participant: str = "",
               action: str = "") -> Response:
    """The queue of the studies the viewer sees; the audit log for admins (it spans every
    study and account)."""
    visible = [s.id for s in membership.visible_studies(db, experimenter=viewer.experimenter)]
    jobs = db.execute(select(TrainingJob, Participant.code, Participant.study_id)
                      .join(Participant, Participant.id == TrainingJob.participant_id)
                      .where(Participant.study_id.in_(visible))
                      .order_by(TrainingJob.id.desc()).limit(500)).all()
    waiting = [j for j in jobs if j[0].status == JobStatus.QUEUED]
    running = [j for j in jobs if j[0].status == JobStatus.RUNNING]
    failures = [j for j in jobs if j[0].status == JobStatus.FAILED][:20]
    now = utcnow()
    workers: dict[str, float] = {}
    for j, _, _ in running:
        if j.worker and j.heartbeat_at:
            age = (now - j.heartbeat_at).total_seconds()
            workers[j.worker] = min(age, workers.get(j.worker, age))
    events = []
    if viewer.experimenter.is_admin:
        q = select(AuditEvent).order_by(AuditEvent.id.desc()).limit(200)
        if participant.strip().isdigit():
            q = q.where(AuditEvent.record_type == "participant",
                        AuditEvent.record_id == int(participant))
        if action.strip():
            q = q.where(AuditEvent.action.startswith(action.strip()))
        events = db.scalars(q).all()
    return page(request, "operations.html", viewer=viewer, waiting=waiting, running=running,
                failures=failures, workers=workers,
                stale_s=STALE_AFTER / timedelta(seconds=1), events=events,
                filters={"participant": participant, "action": action})


@router.get("/accounts", response_class=HTMLResponse)
@access("admin")
def accounts_page(request: Request, viewer: AdminDep, db: SessionDep,
                  error: str | None = None, status_code: int = 200) -> Response:
    rows = db.scalars(select(Experimenter).order_by(Experimenter.username)).all()
    all_studies = membership.visible_studies(db, experimenter=viewer.experimenter)
    return page(request, "accounts.html", status_code=status_code, viewer=viewer,
                accounts=rows, studies=all_studies, error=error)


@router.post("/accounts", response_class=HTMLResponse)
@access("admin")
def create_account(request: Request, viewer: AdminDep, db: SessionDep,
                   username: Annotated[str, Form()] = "", password: Annotated[str, Form()] = "",
                   admin: Annotated[str, Form()] = "", study_id: Annotated[str, Form()] = ""
                   ) -> Response:
    try:
        exp = membership.create_account(db, by=viewer.experimenter, username=username,
                                        password=password, admin=admin == "on")
        if study_id.isdigit():
            membership.set_member(db, by=viewer.experimenter, study_id=int(study_id),
                                  username=exp.username, role="member")
    except AppError as err:
        db.rollback()
        return accounts_page(request, viewer, db, error=err.message, status_code=422)
    return RedirectResponse("/accounts", status_code=303)


@router.post("/accounts/assign")
@access("admin")
def assign(viewer: AdminDep, db: SessionDep, username: Annotated[str, Form()] = "",
           study_id: Annotated[str, Form()] = "", role: Annotated[str, Form()] = "member"
           ) -> Response:
    if not study_id.isdigit():
        raise Invalid("study: choose a study")
    membership.set_member(db, by=viewer.experimenter, study_id=int(study_id), username=username,
                          role=None if role == "remove" else role)
    return RedirectResponse("/accounts", status_code=303)
