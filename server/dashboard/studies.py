"""Sign-in and sign-out, the studies list and create form, and a study's live overview."""

from __future__ import annotations

from datetime import timedelta
from typing import Annotated

import segno
from fastapi import APIRouter, Form, Request
from fastapi.responses import HTMLResponse, RedirectResponse, Response
from pydantic import ValidationError

from server.dashboard import overview
from server.dashboard.auth import (
    COOKIE,
    LOGIN_COOKIE,
    MemberDep,
    OwnerDep,
    UserDep,
    access,
    new_login_csrf,
    set_session_cookie,
)
from server.dashboard.render import page
from server.deps import SessionDep, SettingsDep
from server.errors import AppError, Forbidden
from server.models.scene_order import SCENE_ORDER_DEFAULT
from server.schemas import StudyCreate
from server.services import accounts, membership, participants, studies, training
from server.services.audit import audit
from server.services.training import PRESETS
from server.worker import enqueue_job
from sim.layout import layout_names
from study.conditions import OrderDesign
from study.questionnaires import QUESTIONNAIRES

router = APIRouter(include_in_schema=False)
BULK_MAX = 100  # participants added at once


def _safe_next(target: str | None) -> str:
    # only a path of this site: never an open redirect to another origin
    return target if target and target.startswith("/") and not target.startswith("//") else "/"


@router.get("/login", response_class=HTMLResponse)
@access("public")
def login_page(request: Request, next: str = "/") -> Response:  # noqa: A002
    token = new_login_csrf()
    resp = page(request, "login.html", login_csrf=token, next=_safe_next(next), error=None)
    resp.set_cookie(LOGIN_COOKIE, token, httponly=True, samesite="strict", path="/login")
    return resp


@router.post("/login", response_class=HTMLResponse)
@access("public")
def login_submit(request: Request, db: SessionDep, settings: SettingsDep,
                 username: Annotated[str, Form()] = "", password: Annotated[str, Form()] = "",
                 csrf: Annotated[str, Form()] = "", next: Annotated[str, Form()] = "/"
                 ) -> Response:  # noqa: A002
    expected = request.cookies.get(LOGIN_COOKIE)
    fresh = new_login_csrf()

    def again(message: str, status: int) -> Response:
        resp = page(request, "login.html", status_code=status, login_csrf=fresh,
                    next=_safe_next(next), error=message, username=username)
        resp.set_cookie(LOGIN_COOKIE, fresh, httponly=True, samesite="strict", path="/login")
        return resp

    if not expected or csrf != expected:
        return again("The sign-in form expired; please sign in again.", 403)
    if not username or not password:
        return again("Enter your username and password.", 422)
    try:
        token = accounts.login(db, username=username, password=password, settings=settings)
    except AppError as err:
        msg = ("Wrong username or password. Check both and try again."
               if err.status_code == 401 else err.message)
        return again(msg, err.status_code)
    resp = RedirectResponse(_safe_next(next), status_code=303)
    set_session_cookie(resp, request, token,
                       int(timedelta(hours=settings.token_ttl_hours).total_seconds()))
    resp.delete_cookie(LOGIN_COOKIE, path="/login")
    return resp


@router.post("/logout")
@access("user")
def logout(viewer: UserDep, db: SessionDep) -> Response:
    accounts.logout(db, token=viewer.token)  # the token is revoked, not only forgotten
    resp = RedirectResponse("/login", status_code=303)
    resp.delete_cookie(COOKIE, path="/")
    return resp


def _form_ctx(**extra) -> dict:
    return {"layouts": layout_names(), "presets": list(PRESETS),
            "orders": [o.value for o in OrderDesign], "questionnaires": list(QUESTIONNAIRES),
            "scene_order_default": SCENE_ORDER_DEFAULT, **extra}


@router.get("/", response_class=HTMLResponse)
@access("user")
def studies_page(request: Request, viewer: UserDep, db: SessionDep) -> Response:
    rows = membership.visible_studies(db, experimenter=viewer.experimenter)
    return page(request, "studies.html", viewer=viewer, studies=rows, errors={}, values={},
                **_form_ctx())


def _validation_errors(err: ValidationError) -> dict[str, str]:
    # the API's own messages (server.errors formats the same pydantic errors for REST)
    return {".".join(str(p) for p in e["loc"]) or "form": e["msg"] for e in err.errors()}


@router.post("/studies", response_class=HTMLResponse)
@access("user")
async def create_study(request: Request, viewer: UserDep, db: SessionDep) -> Response:
    form = await request.form()
    values = {k: form.get(k, "") for k in ("name", "description", "demos_per_scenario",
                                           "training_preset", "condition_order",
                                           "scene_order", "consent_text")}
    chosen_layouts = form.getlist("layouts")
    chosen_q = form.getlist("questionnaires")
    errors: dict[str, str] = {}
    body = None
    try:
        dps = values["demos_per_scenario"].strip()  # a form sends text; the API wants an int
        body = StudyCreate(name=values["name"], description=values["description"],
                           demos_per_scenario=int(dps) if dps.lstrip("-").isdigit() else (dps or 3),
                           training_preset=values["training_preset"] or "paper",
                           scene_order=values["scene_order"] or SCENE_ORDER_DEFAULT)
    except ValidationError as err:
        errors = _validation_errors(err)
    if not chosen_layouts:
        errors["layouts"] = "choose at least one layout"
    if values["condition_order"] not in [o.value for o in OrderDesign]:
        errors["condition_order"] = f"one of {', '.join(o.value for o in OrderDesign)}"
    if body is not None and not errors:
        try:
            study = membership.create_study(
                db, experimenter=viewer.experimenter, name=body.name,
                description=body.description, demos_per_scenario=body.demos_per_scenario,
                training_preset=body.training_preset, scene_order=body.scene_order)
            membership.set_options(db, by=viewer.experimenter, study_id=study.id,
                                   condition_order=values["condition_order"],
                                   layouts=chosen_layouts, consent_text=values["consent_text"],
                                   questionnaires=chosen_q)
            return RedirectResponse(f"/studies/{study.id}", status_code=303)
        except AppError as err:
            field, _, msg = err.message.partition(": ")
            errors[field if msg else "form"] = msg or err.message
    rows = membership.visible_studies(db, experimenter=viewer.experimenter)
    values["layouts"], values["questionnaires"] = chosen_layouts, chosen_q
    return page(request, "studies.html", status_code=422, viewer=viewer, studies=rows,
                errors=errors, values=values, **_form_ctx())


def _grid_ctx(db, viewer, study_id: int, **extra) -> dict:
    study = studies.get_study(db, study_id)
    layouts, rows = overview.grid(db, study)
    return {"viewer": viewer, "study": study, "layouts": layouts, "rows": rows,
            "ready": overview.ready_to_train(rows, layouts),
            "auto_train": membership.auto_train(db, study_id=study_id), **extra}


def _start(db, settings, viewer, pairs: list[tuple[int, str]]) -> list[str]:
    errors = []
    for pid, lay in pairs:
        try:
            job = training.create_job(db, participant=participants.get_participant(db, pid),
                                      layout=lay, actor=viewer.actor)
            enqueue_job(settings, job.id)  # after its commit
        except AppError as err:
            db.rollback()
            errors.append(err.message)
    return errors


@router.get("/studies/{study_id}", response_class=HTMLResponse)
@access("member")
def study_page(request: Request, study_id: int, viewer: MemberDep, db: SessionDep) -> Response:
    audit(db, actor=viewer.actor, action="view", record_type="study", record_id=study_id,
          detail={"page": "overview"})
    db.commit()
    ctx = _grid_ctx(db, viewer, study_id, invites=[], members=membership.members(
        db, study_id=study_id), options=membership.options(db, study_id=study_id))
    return page(request, "study.html", **ctx)


@router.get("/studies/{study_id}/grid", response_class=HTMLResponse)
@access("member")
def study_grid(request: Request, study_id: int, viewer: MemberDep, db: SessionDep,
               settings: SettingsDep) -> Response:
    """The grid alone, polled by htmx (not audited: the page view was). With the study's
    auto-start option on, a participant whose demos of a layout are complete gets its
    training started here (decision: the running dashboard is the one place that watches
    every participant; with no dashboard open, "Start all ready" does it later)."""
    ctx = _grid_ctx(db, viewer, study_id)
    if ctx["auto_train"] and ctx["ready"]:
        _start(db, settings, viewer, ctx["ready"])
        ctx = _grid_ctx(db, viewer, study_id)
    return page(request, "_grid.html", **ctx)


def _qr(url: str) -> str:
    return segno.make(url, error="m").svg_inline(scale=3, title="invite link QR code")


@router.post("/studies/{study_id}/participants", response_class=HTMLResponse)
def bulk_add(request: Request, study_id: int, viewer: MemberDep, db: SessionDep,
             settings: SettingsDep, count: Annotated[str, Form()] = "1") -> Response:
    if not count.strip().isdigit() or not 1 <= int(count) <= BULK_MAX:
        return page(request, "_invites.html", status_code=422, viewer=viewer, invites=[],
                    error=f"count: a whole number from 1 to {BULK_MAX}")
    invites = []
    for _ in range(int(count)):
        p, token = participants.create_participant(db, study_id=study_id, actor=viewer.actor)
        url = participants.invite_url(settings, token)
        invites.append({"id": p.id, "code": p.code, "url": url, "qr": _qr(url)})
    return page(request, "_invites.html", viewer=viewer, invites=invites, error=None)


bulk_add.access = "member"


@router.post("/studies/{study_id}/start-ready", response_class=HTMLResponse)
@access("member")
def start_ready(request: Request, study_id: int, viewer: MemberDep, db: SessionDep,
                settings: SettingsDep) -> Response:
    ctx = _grid_ctx(db, viewer, study_id)
    errors = _start(db, settings, viewer, ctx["ready"])
    return page(request, "_grid.html", **_grid_ctx(db, viewer, study_id, errors=errors))


@router.post("/studies/{study_id}/options")
@access("member")
def set_options(study_id: int, viewer: MemberDep, db: SessionDep,
                auto_train: Annotated[str, Form()] = "off") -> Response:
    membership.set_auto_train(db, by=viewer.experimenter, study_id=study_id,
                              on=auto_train == "on")
    return RedirectResponse(f"/studies/{study_id}", status_code=303)


@router.post("/studies/{study_id}/members")
@access("owner")
def set_member(study_id: int, viewer: OwnerDep, db: SessionDep,
               username: Annotated[str, Form()] = "", role: Annotated[str, Form()] = "member"
               ) -> Response:
    if not viewer.manage:
        raise Forbidden("only an owner or an admin changes the members")
    membership.set_member(db, by=viewer.experimenter, study_id=study_id, username=username,
                          role=None if role == "remove" else role)
    return RedirectResponse(f"/studies/{study_id}", status_code=303)
