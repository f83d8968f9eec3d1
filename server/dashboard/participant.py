"""A participant's page: demonstrations (plots, kept/discarded), answers, training jobs with a
live progress bar and fidelity badge, policies with downloads, invites, withdrawal."""

from __future__ import annotations

import tempfile
from pathlib import Path
from typing import Annotated

from fastapi import APIRouter, Form, Request
from fastapi.responses import FileResponse, HTMLResponse, RedirectResponse, Response
from sqlalchemy import func, select

from demos.plots import plot_demo
from demos.processing import DemoRejected, process_stroke
from demos.stroke import Stroke
from server.dashboard import overview
from server.dashboard.auth import MemberDep, OwnerDep, access
from server.dashboard.render import page
from server.dashboard.studies import _qr
from server.deps import SessionDep, SettingsDep
from server.errors import Invalid, NotFound
from server.models import Base, Demonstration, Policy, SurveyResponse, TrainingJob
from server.security import new_token, token_hash
from server.services import demos, participants, studies, training
from server.services.audit import audit
from server.services.training import PRESETS
from server.worker import enqueue_job

router = APIRouter(include_in_schema=False)


def _jobs_ctx(db, viewer, participant_id: int) -> dict:
    p = participants.get_participant(db, participant_id)
    study = studies.get_study(db, p.study_id)
    layouts, rows = overview.grid(db, study, participant_id=p.id)
    jobs = db.execute(select(TrainingJob).where(TrainingJob.participant_id == p.id)
                      .order_by(TrainingJob.id.desc())).scalars().all()
    policies = {pol.job_id: pol for pol in db.scalars(
        select(Policy).where(Policy.participant_id == p.id))}
    cells = []
    for j in jobs:
        pol = policies.get(j.id)
        cell = overview.JobCell(j.id, j.status, j.epoch, j.total_epochs, j.error, j.started_at,
                                pol.id if pol else None)
        if pol is not None:
            cell.fidelity, cell.badge = pol.fidelity, overview.fidelity_badge(pol.fidelity)
        cells.append((j, cell, training.latest_metrics(db, j)))
    return {"viewer": viewer, "p": p, "study": study, "layouts": layouts,
            "row": rows[0] if rows else None, "jobs": cells, "presets": list(PRESETS)}


@router.get("/participants/{participant_id}", response_class=HTMLResponse)
@access("member")
def participant_page(request: Request, participant_id: int, viewer: MemberDep,
                     db: SessionDep, settings: SettingsDep) -> Response:
    ctx = _jobs_ctx(db, viewer, participant_id)
    audit(db, actor=viewer.actor, action="view", record_type="participant",
          record_id=participant_id, detail={"page": "participant"})
    db.commit()
    rows = db.execute(select(Demonstration.id, Demonstration.layout, Demonstration.scenario,
                             Demonstration.kept, Demonstration.summary, Demonstration.created_at)
                      .where(Demonstration.participant_id == participant_id)
                      .order_by(Demonstration.layout, Demonstration.scenario,
                                Demonstration.id)).all()
    by_layout: dict[str, dict[int, list]] = {}
    for r in rows:
        by_layout.setdefault(r.layout, {}).setdefault(r.scenario, []).append(r)
    answers = db.scalars(select(SurveyResponse).where(
        SurveyResponse.participant_id == participant_id).order_by(
        SurveyResponse.questionnaire, SurveyResponse.condition, SurveyResponse.item)).all()
    files = {pol.id: training.policy_files(settings, pol) for pol in db.scalars(
        select(Policy).where(Policy.participant_id == participant_id))}
    return page(request, "participant.html", demos=by_layout, answers=answers,
                files=files, invite=None, **ctx)


@router.get("/participants/{participant_id}/jobs", response_class=HTMLResponse)
@access("member")
def jobs_fragment(request: Request, participant_id: int, viewer: MemberDep,
                  db: SessionDep) -> Response:
    """The training jobs alone, polled by htmx every 2 s (not audited: the page view was)."""
    return page(request, "_jobs.html", **_jobs_ctx(db, viewer, participant_id))


@router.post("/participants/{participant_id}/training", response_class=HTMLResponse)
@access("member")
def start_training(request: Request, participant_id: int, viewer: MemberDep, db: SessionDep,
                   settings: SettingsDep, layout: Annotated[str, Form()] = "",
                   preset: Annotated[str, Form()] = "") -> Response:
    p = participants.get_participant(db, participant_id)
    try:
        job = training.create_job(db, participant=p, layout=layout,
                                  preset_name=preset or None, actor=viewer.actor)
        enqueue_job(settings, job.id)
        error = None
    except Invalid as err:
        db.rollback()
        error = err.message
    return page(request, "_jobs.html", status_code=422 if error else 200, error=error,
                **_jobs_ctx(db, viewer, participant_id))


@router.post("/training-jobs/{training_job_id}/cancel", response_class=HTMLResponse)
@access("member")
def cancel(request: Request, training_job_id: int, viewer: MemberDep,
           db: SessionDep) -> Response:
    job = training.cancel_job(db, job=training.get_job(db, training_job_id), actor=viewer.actor)
    return page(request, "_jobs.html", **_jobs_ctx(db, viewer, job.participant_id))


@router.post("/training-jobs/{training_job_id}/retry", response_class=HTMLResponse)
@access("member")
def retry(request: Request, training_job_id: int, viewer: MemberDep, db: SessionDep,
          settings: SettingsDep) -> Response:
    """A new job with the same layout, preset and config as a failed or cancelled one."""
    old = training.get_job(db, training_job_id)
    if old.status not in ("failed", "cancelled"):
        raise Invalid(f"training job {old.id} is {old.status}; only a failed or cancelled job "
                      "is retried")
    job = training.create_job(db, participant=participants.get_participant(db, old.participant_id),
                              layout=old.layout, preset_name=old.preset, actor=viewer.actor)
    job.config, job.total_epochs = old.config, old.total_epochs  # the same overrides
    db.commit()
    enqueue_job(settings, job.id)
    return page(request, "_jobs.html", **_jobs_ctx(db, viewer, old.participant_id))


@router.get("/demonstrations/{demonstration_id}/plot.png")
@access("member")
def demo_plot(demonstration_id: int, viewer: MemberDep, db: SessionDep) -> Response:
    """The top-down plot of the CLI (``demos.plots.plot_demo``): the drawn points and the
    executed path coloured by speed."""
    d = demos.get_demo(db, demonstration_id)
    stroke = Stroke.model_validate(d.stroke)
    try:
        processed, reason = process_stroke(stroke), None
    except DemoRejected as rej:  # processing changed since it was stored
        processed, reason = None, rej.reason
    with tempfile.TemporaryDirectory() as tmp:
        out = plot_demo(stroke, processed, Path(tmp) / "demo.png", reason=reason)
        body = out.read_bytes()
    return Response(body, media_type="image/png",
                    headers={"Cache-Control": "private, max-age=3600"})


@router.post("/demonstrations/{demonstration_id}/kept")
@access("member")
def set_kept(demonstration_id: int, viewer: MemberDep, db: SessionDep,
             kept: Annotated[str, Form()] = "yes") -> Response:
    d = demos.set_kept(db, demo=demos.get_demo(db, demonstration_id), kept=kept == "yes",
                       actor=viewer.actor)
    return RedirectResponse(f"/participants/{d.participant_id}#demo-{d.id}", status_code=303)


@router.get("/policies/{policy_id}/download/{name}")
@access("member")
def download_policy(policy_id: int, name: str, viewer: MemberDep, db: SessionDep,
                    settings: SettingsDep) -> Response:
    pol = training.get_policy(db, policy_id)
    path = training.policy_files(settings, pol).get(name)
    if path is None:
        raise NotFound(f"policy {policy_id} has no {name} file")
    audit(db, actor=viewer.actor, action="policy.download", record_type="policy",
          record_id=policy_id, detail={"file": name})
    db.commit()
    return FileResponse(path, filename=f"policy_{policy_id}_{path.name}")


@router.post("/participants/{participant_id}/invite", response_class=HTMLResponse)
@access("member")
def reissue_invite(request: Request, participant_id: int, viewer: MemberDep, db: SessionDep,
                   settings: SettingsDep) -> Response:
    """A new invite link (the old one stops working); shown once, like at enrolment."""
    p = participants.get_participant(db, participant_id)
    token = participants.new_invite_token(db, participant=p)
    audit(db, actor=viewer.actor, action="participant.invite_reissue",
          record_type="participant", record_id=p.id)
    db.commit()
    url = participants.invite_url(settings, token)
    return page(request, "_invites.html", viewer=viewer, error=None,
                invites=[{"id": p.id, "code": p.code, "url": url, "qr": _qr(url)}])


@router.post("/participants/{participant_id}/revoke", response_class=HTMLResponse)
@access("member")
def revoke_invite(request: Request, participant_id: int, viewer: MemberDep,
                  db: SessionDep) -> Response:
    """The invite link stops working; no new one is issued until "Reissue"."""
    p = participants.get_participant(db, participant_id)
    p.invite_token_hash = token_hash(new_token())  # a hash of a token nobody holds
    audit(db, actor=viewer.actor, action="participant.invite_revoke",
          record_type="participant", record_id=p.id)
    db.commit()
    return page(request, "_invites.html", viewer=viewer, invites=[], error=None,
                message=f"The invite link of {p.code} no longer works.")


def _their_rows(db, participant_id: int) -> dict[str, int]:
    return {t.name: n for t in Base.metadata.sorted_tables if "participant_id" in t.c
            if (n := db.scalar(select(func.count()).select_from(t).where(
                t.c.participant_id == participant_id)))}


@router.post("/participants/{participant_id}/withdraw", response_class=HTMLResponse)
@access("owner")
def withdraw(request: Request, participant_id: int, viewer: OwnerDep, db: SessionDep,
             settings: SettingsDep, code: Annotated[str, Form()] = "") -> Response:
    p = participants.get_participant(db, participant_id)
    if code.strip() != p.code:
        raise Invalid(f"type the participant's code {p.code} exactly to withdraw them; "
                      "nothing was deleted")
    study_id, pcode = p.study_id, p.code
    counts = _their_rows(db, participant_id)
    n_files = sum(len(training.policy_files(settings, pol)) for pol in db.scalars(
        select(Policy).where(Policy.participant_id == participant_id)))
    participants.withdraw(db, participant_id=participant_id, settings=settings,
                          actor=viewer.actor)
    return page(request, "withdrawn.html", viewer=viewer, code=pcode, study_id=study_id,
                counts=counts, n_files=n_files)
