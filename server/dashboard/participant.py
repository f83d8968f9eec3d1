"""A participant's page: demonstrations (plots, kept/discarded, replay), answers, training jobs
with a live progress bar, curve and fidelity badge, policies with downloads, the evaluation
(:mod:`.evaluation`), the real-robot run (:mod:`.realrobot`), invites, withdrawal."""

from __future__ import annotations

import json
import tempfile
from pathlib import Path
from typing import Annotated

from fastapi import APIRouter, Form, Request
from fastapi.responses import FileResponse, HTMLResponse, RedirectResponse, Response
from markupsafe import Markup
from pydantic import ValidationError
from sqlalchemy import func, select

from demos.plots import plot_demo
from demos.processing import DemoRejected, process_stroke
from demos.stroke import Stroke
from server.dashboard import evaluation as eval_page
from server.dashboard import overview, realrobot
from server.dashboard.auth import MemberDep, OwnerDep, access
from server.dashboard.curve import curve_svg
from server.dashboard.render import page, render
from server.dashboard.replay import frames_json, replay_or_reason
from server.dashboard.studies import _qr
from server.deps import SessionDep, SettingsDep
from server.errors import AppError, Invalid, NotFound
from server.models import Base, Demonstration, Policy, SurveyResponse, TrainingJob
from server.schemas import JobCreate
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
    cells, curves, newest = [], {}, set()
    for j in jobs:
        pol = policies.get(j.id)
        cell = overview.JobCell(j.id, j.status, j.epoch, j.total_epochs, j.error, j.started_at,
                                pol.id if pol else None)
        if pol is not None:
            cell.fidelity, cell.badge = pol.fidelity, overview.fidelity_badge(pol.fidelity)
        cells.append((j, cell, training.latest_metrics(db, j)))
        # the live curve: every running job's, and the newest job's of each layout
        if j.status == "running" or j.layout not in newest:
            newest.add(j.layout)
            if rows_ := training.job_metrics(db, j):
                curves[j.id] = curve_svg(j.id, rows_, j.total_epochs)
    return {"viewer": viewer, "p": p, "study": study, "layouts": layouts,
            "row": rows[0] if rows else None, "jobs": cells, "curves": curves,
            "presets": list(PRESETS)}


def _blind_answers(answers: list, ev) -> list[dict]:
    """The answers table's rows, with an evaluation condition named as the participant saw it
    until they have finished (see :mod:`.evaluation`)."""
    names = eval_page.condition_names(ev)
    return [{"questionnaire": a.questionnaire, "item": a.item, "score": a.score,
             "condition": names.get(a.condition, a.condition) if a.questionnaire != "real_robot"
             else a.condition} for a in answers]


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
    ev_ctx = eval_page.section_ctx(db, viewer, ctx["p"])
    # the sections are the fragments their actions answer with, rendered in their own context
    sections = {"evaluation_html": Markup(render(request, "_evaluation.html", **ev_ctx)),
                "realrobot_html": Markup(render(request, "_realrobot.html",
                                                **realrobot.section_ctx(db, viewer, ctx["p"])))}
    return page(request, "participant.html", demos=by_layout,
                answers=_blind_answers(answers, ev_ctx["ev"]), files=files, invite=None,
                form=_form_defaults(ctx["study"]), **sections, **ctx)


@router.get("/participants/{participant_id}/jobs", response_class=HTMLResponse)
@access("member")
def jobs_fragment(request: Request, participant_id: int, viewer: MemberDep,
                  db: SessionDep) -> Response:
    """The training jobs alone, polled by htmx every 2 s (not audited: the page view was)."""
    return page(request, "_jobs.html", **_jobs_ctx(db, viewer, participant_id))


def _form_defaults(study) -> dict:
    return {"layout": "", "preset": "", "epochs": "", "steps_per_epoch": "", "other": "",
            "study_preset": PRESETS[study.training_preset]}


def _json_value(text: str):
    # (decision) a typed value is read as JSON ("3" is 3, "[32, 32]" a list, "true" a boolean)
    # and anything else as a string: the same value a REST body would carry, so the same checks
    # and the same messages apply
    try:
        return json.loads(text)
    except ValueError:
        return text


def parse_overrides(form: dict[str, str]) -> dict:
    """The overrides a training form names: its epochs and steps-per-epoch fields and one
    ``name = value`` per line of its other fields (``Invalid`` naming a line it cannot read)."""
    out = {k: _json_value(form[k].strip()) for k in ("epochs", "steps_per_epoch")
           if form.get(k, "").strip()}
    for line in form.get("other", "").splitlines():
        if not line.strip() or line.lstrip().startswith("#"):
            continue
        name, eq, value = line.partition("=")
        if not eq or not name.strip():
            raise Invalid(f"overrides: write one field per line as name = value, got "
                          f"{line.strip()!r}")
        out[name.strip()] = _json_value(value.strip())
    return out


@router.post("/participants/{participant_id}/training", response_class=HTMLResponse)
@access("member")
async def start_training(request: Request, participant_id: int, viewer: MemberDep,
                         db: SessionDep, settings: SettingsDep) -> Response:
    """Start a training with the study's preset or another, and field overrides, validated as
    ``POST /participants/{id}/training-jobs`` validates them (the same messages)."""
    p = participants.get_participant(db, participant_id)
    raw = await request.form()
    form = {k: str(raw.get(k, "")) for k in ("layout", "preset", "epochs", "steps_per_epoch",
                                           "other")}
    message = error = None
    try:
        try:
            body = JobCreate(layout=form["layout"], preset=form["preset"] or None,
                             overrides=parse_overrides(form))
        except ValidationError as err:  # worded as server.errors words the REST 422
            raise Invalid("; ".join(f"{'.'.join(str(x) for x in e['loc']) or 'body'}: "
                                    f"{e['msg']}" for e in err.errors()[:10])) from None
        job = training.create_job(db, participant=p, layout=body.layout,
                                  preset_name=body.preset, overrides=body.overrides,
                                  actor=viewer.actor)
        enqueue_job(settings, job.id)  # after its commit
        message = (f"Training job {job.id} queued: {job.layout}, preset {job.preset}"
                   + (f", overrides {json.dumps(body.overrides)}" if body.overrides else ""))
    except AppError as err:
        db.rollback()
        error = err.message
    ctx = _jobs_ctx(db, viewer, participant_id)
    values = {**_form_defaults(ctx["study"]), **(form if error else {})}
    return page(request, "_train_form.html", status_code=422 if error else 200,
                train_error=error, message=message, form=values, oob=True, **ctx)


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


@router.get("/demonstrations/{demonstration_id}/replay", response_class=HTMLResponse)
@access("member")
def demo_replay(request: Request, demonstration_id: int, viewer: MemberDep,
                db: SessionDep) -> Response:
    """The replay of one demonstration (``replay.js`` animates it), loaded on request."""
    d = demos.get_demo(db, demonstration_id)
    data, reason = replay_or_reason(Stroke.model_validate(d.stroke))
    return page(request, "_replay.html", viewer=viewer, d=d, r=data, reason=reason,
                frames=frames_json(data) if data else "",
                n_frames=len(data["frames"]) if data else 0)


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
