"""The dashboard's sign-in: a cookie session with CSRF protection; the REST API keeps Bearer.

The session cookie carries an ordinary experimenter token (``accounts.login``: stored hashed,
expiring, revoked at sign-out), HttpOnly and SameSite=Strict (Secure over https). Every form and
htmx action carries a CSRF token: an HMAC of the session token, so it needs no storage and is
useless without the cookie it belongs to. The sign-in form has its own double-submit token.

Each page and action declares who may use it (:func:`access`): ``public``, ``user`` (any signed
in experimenter), ``member`` or ``owner`` of the study the path's record belongs to, ``admin``.
The auth-matrix test reads these declarations from the route table.
"""

from __future__ import annotations

import hashlib
import hmac
import secrets
from collections.abc import Callable
from dataclasses import dataclass
from typing import Annotated, Any
from urllib.parse import quote

from fastapi import Depends, Request
from sqlalchemy.orm import Session

from server.deps import SessionDep
from server.errors import AppError, Forbidden
from server.models import Experimenter
from server.services import accounts, membership

COOKIE = "navstudy_session"
LOGIN_COOKIE = "navstudy_login_csrf"
CSRF_FIELD = "csrf"
CSRF_HEADER = "X-CSRF-Token"
LEVELS = ("public", "user", "member", "owner", "admin")


class LoginRequired(AppError):
    """No (or an expired) session: pages redirect to the sign-in page, htmx gets 401."""

    status_code = 401


def csrf_for(session_token: str) -> str:
    return hmac.new(session_token.encode(), b"navstudy-csrf", hashlib.sha256).hexdigest()


def new_login_csrf() -> str:
    return secrets.token_urlsafe(24)


def set_session_cookie(response: Any, request: Request, token: str, max_age: int) -> None:
    response.set_cookie(COOKIE, token, max_age=max_age, httponly=True, samesite="strict",
                        secure=request.url.scheme == "https", path="/")


@dataclass(frozen=True)
class Viewer:
    """The signed-in experimenter, their role in the page's study (if any) and CSRF token."""

    experimenter: Experimenter
    token: str
    role: str | None = None
    study_id: int | None = None

    @property
    def csrf(self) -> str:
        return csrf_for(self.token)

    @property
    def actor(self) -> str:
        return membership.actor(self.experimenter)

    @property
    def manage(self) -> bool:
        return membership.may_manage(self.role)


async def _check_csrf(request: Request, token: str) -> None:
    if request.method in ("GET", "HEAD"):
        return
    sent = request.headers.get(CSRF_HEADER)
    if sent is None:
        ctype = request.headers.get("content-type", "")
        if ctype.startswith(("application/x-www-form-urlencoded", "multipart/form-data")):
            sent = (await request.form()).get(CSRF_FIELD)
    if not sent or not hmac.compare_digest(str(sent), csrf_for(token)):
        raise Forbidden("the form's CSRF token is missing or wrong; reload the page and retry")


def _signed_in(request: Request, db: Session) -> tuple[Experimenter, str]:
    token = request.cookies.get(COOKIE)
    exp = accounts.experimenter_for_token(db, token) if token else None
    if exp is None:
        raise LoginRequired("sign in first")
    return exp, token


def _study_of_path(db: Session, request: Request) -> int | None:
    for param, raw in request.path_params.items():
        if param.endswith("_id") and str(raw).isdigit():
            found = membership.study_of(db, param, int(raw))
            if found is None:
                from server.errors import NotFound
                raise NotFound(f"{param.removesuffix('_id').replace('_', ' ')} {raw} not found")
            return found
    return None


def _viewer(level: str) -> Callable[..., Any]:
    async def dep(request: Request, db: SessionDep) -> Viewer:
        exp, token = _signed_in(request, db)
        await _check_csrf(request, token)
        if level == "admin":
            membership.require_admin(exp)
        study_id = _study_of_path(db, request) if level in ("member", "owner") else None
        role = None
        if study_id is not None:
            role = membership.require(db, experimenter=exp, study_id=study_id,
                                      manage=level == "owner")
        return Viewer(exp, token, role, study_id)
    return dep


UserDep = Annotated[Viewer, Depends(_viewer("user"))]
MemberDep = Annotated[Viewer, Depends(_viewer("member"))]
OwnerDep = Annotated[Viewer, Depends(_viewer("owner"))]
AdminDep = Annotated[Viewer, Depends(_viewer("admin"))]


def access(level: str) -> Callable[[Callable[..., Any]], Callable[..., Any]]:
    """Declare who may use a page or action (read by the auth-matrix test)."""
    assert level in LEVELS

    def mark(fn: Callable[..., Any]) -> Callable[..., Any]:
        fn.access = level  # type: ignore[attr-defined]
        return fn
    return mark


def login_redirect(request: Request) -> str:
    return f"/login?next={quote(request.url.path)}"
