"""Experimenter accounts: creation, login and bearer tokens.

Services hold the logic and all queries; routers only translate HTTP. Every function takes the
session and keyword-only arguments, raises :mod:`server.errors` types, and commits itself when
it changes something, so "saved" is never said before the data is in the database.
"""

from __future__ import annotations

import math
import re
from datetime import datetime, timedelta

from sqlalchemy import bindparam, delete, select
from sqlalchemy.orm import Session

from server.errors import (
    Conflict,
    Forbidden,
    Invalid,
    NotAuthenticated,
    NotFound,
    TooManyRequests,
)
from server.models import ApiToken, Experimenter, Participant, Study, utcnow
from server.models.hardening_auth import InviteLifetime, LoginFailure
from server.security import hash_password, new_token, token_hash, verify_password
from server.services.audit import audit
from server.settings import Settings


def create_experimenter(db: Session, *, username: str, password: str) -> Experimenter:
    username = username.strip()
    if not re.fullmatch(r"[A-Za-z0-9_.@-]{1,100}", username):
        raise Invalid("username: use 1-100 letters, digits or _ . @ -")
    if len(password) < 8:
        raise Invalid("password: use at least 8 characters")
    if db.scalar(select(Experimenter).where(Experimenter.username == username)):
        raise Conflict(f"experimenter {username!r} already exists")
    exp = Experimenter(username=username, password_hash=hash_password(password))
    db.add(exp)
    db.flush()
    audit(db, actor="system", action="experimenter.create", record_type="experimenter",
          record_id=exp.id)
    db.commit()
    return exp


# An unknown username costs the same scrypt work as a wrong password, so the answer time does
# not tell whether an account exists (one hash of a random password, made once per process).
_NO_ACCOUNT_HASH = hash_password(new_token())


def _key(kind: str, value: str) -> str:
    return token_hash(f"{kind}:{value}")


def _throttle(db: Session, keys: list[tuple[str, int]], settings: Settings) -> None:
    """429 when any key has its limit of failures within the window (the oldest must age out).

    (decision) A locked username also refuses its correct password until the window passes:
    otherwise guessing goes on at full speed. The window is short (10 minutes by default), so a
    locked-out experimenter waits minutes, not hours.
    """
    since = utcnow() - timedelta(seconds=settings.login_window_s)
    for key, limit in keys:
        times = db.scalars(select(LoginFailure.at).where(
            LoginFailure.key_hash == key, LoginFailure.at > since)
            .order_by(LoginFailure.at.desc()).limit(limit)).all()
        if len(times) >= limit:
            wait = (times[-1] - since).total_seconds()
            raise TooManyRequests(f"too many failed logins; try again in {math.ceil(wait)} s",
                                  retry_after_s=wait)


def login(db: Session, *, username: str, password: str, settings: Settings,
          client: str = "unknown") -> str:
    """Check the password and return a new bearer token (stored hashed, expiring).

    Failures are throttled per username and per client address (429 with Retry-After).
    """
    user_key, client_key = _key("user", username), _key("client", client)
    _throttle(db, [(user_key, settings.login_max_failures_user),
                   (client_key, settings.login_max_failures_client)], settings)
    exp = db.scalar(select(Experimenter).where(Experimenter.username == username))
    ok = verify_password(password, exp.password_hash if exp else _NO_ACCOUNT_HASH)
    if exp is None or not ok:
        db.add_all([LoginFailure(key_hash=user_key), LoginFailure(key_hash=client_key)])
        db.execute(delete(LoginFailure).where(  # old failures count no more
            LoginFailure.at < utcnow() - timedelta(seconds=settings.login_window_s)))
        db.commit()
        raise NotAuthenticated("wrong username or password")
    db.execute(delete(LoginFailure).where(LoginFailure.key_hash == user_key))
    token = new_token()
    db.add(ApiToken(experimenter_id=exp.id, token_hash=token_hash(token),
                    expires_at=utcnow() + timedelta(hours=settings.token_ttl_hours)))
    audit(db, actor=f"experimenter:{exp.id}", action="auth.login", record_type="experimenter",
          record_id=exp.id)
    db.commit()
    return token


# The two token lookups, built once (issue 19 item 14). Building a select and its cache key
# cost as much as running it (0.8 of 1.3 ms), and the old path made three queries for a
# participant's token (the experimenter miss, the participant, the study's invite lifetime).
_PARTICIPANT_BY_TOKEN = (
    select(Participant, InviteLifetime.days)
    .outerjoin(InviteLifetime, InviteLifetime.study_id == Participant.study_id)
    .where(Participant.invite_token_hash == bindparam("token_hash")))
_EXPERIMENTER_BY_TOKEN = (
    select(Experimenter, ApiToken.expires_at)
    .join(ApiToken, ApiToken.experimenter_id == Experimenter.id)
    .where(ApiToken.token_hash == bindparam("token_hash")))


def experimenter_for_token(db: Session, token: str) -> Experimenter | None:
    """The experimenter of a live token. A token without an expiry is not live: every
    experimenter token expires (rows from before that rule included)."""
    return _live_experimenter(db, token_hash(token))


def _live_experimenter(db: Session, hashed: str) -> Experimenter | None:
    found = db.execute(_EXPERIMENTER_BY_TOKEN, {"token_hash": hashed}).first()
    if found is None or found.expires_at is None or found.expires_at < utcnow():
        return None
    return found[0]


def logout(db: Session, *, token: str) -> None:
    """Revoke this one token (the caller's own)."""
    row = db.scalar(select(ApiToken).where(ApiToken.token_hash == token_hash(token)))
    if row is not None:
        db.delete(row)
        audit(db, actor=f"experimenter:{row.experimenter_id}", action="auth.logout",
              record_type="experimenter", record_id=row.experimenter_id)
        db.commit()


def revoke_tokens(db: Session, *, admin: Experimenter, username: str) -> int:
    """An admin revokes every token of ``username``; returns how many there were."""
    if not getattr(admin, "is_admin", False):
        raise Forbidden("revoking another account's tokens needs an admin account")
    exp = db.scalar(select(Experimenter).where(Experimenter.username == username))
    if exp is None:
        raise NotFound(f"no experimenter {username!r}")
    n = db.execute(delete(ApiToken).where(ApiToken.experimenter_id == exp.id)).rowcount
    audit(db, actor=f"experimenter:{admin.id}", action="auth.revoke",
          record_type="experimenter", record_id=exp.id)
    db.commit()
    return n


def invite_lifetime_days(db: Session, *, study_id: int, settings: Settings) -> float:
    row = db.scalar(select(InviteLifetime).where(InviteLifetime.study_id == study_id))
    return _days_or_default(row.days if row is not None else None, settings)


def _days_or_default(days: float | None, settings: Settings) -> float:
    """A study's invite lifetime, or the server's default where the study set none."""
    return days if days is not None else settings.invite_ttl_days


def set_invite_lifetime(db: Session, *, study: Study, days: float, actor: str) -> float:
    """Set how long the study's invite links live, counted from each participant's creation."""
    row = db.scalar(select(InviteLifetime).where(InviteLifetime.study_id == study.id))
    if row is None:
        row = InviteLifetime(study_id=study.id, days=days)
        db.add(row)
    row.days = days
    audit(db, actor=actor, action="study.invite_lifetime", record_type="study",
          record_id=study.id)
    db.commit()
    return days


def invite_expires_at(db: Session, *, participant: Participant, settings: Settings,
                      days: float | None = None) -> datetime:
    """(decision) An invite lives from the participant's creation for the study's lifetime, so
    one link serves the demonstration and the evaluation appointments; a new link (a new token)
    does not extend it. ``days``: the study's lifetime when already read with the participant
    (:func:`principal_for_token`); else it is looked up."""
    if days is None:
        days = invite_lifetime_days(db, study_id=participant.study_id, settings=settings)
    return participant.created_at + timedelta(days=days)


def principal_for_token(db: Session, token: str, settings: Settings
                        ) -> Experimenter | Participant | None:
    """Whoever a live token belongs to: an experimenter, a participant, or None.

    (decision) An invite token is tried first, with its study's invite lifetime in the same
    query: a participant's request (a stroke, under load) is then one query. An experimenter's
    token costs a participant miss first. Both kinds come from
    :func:`server.security.new_token` (256 random bits), so no token is in both tables.
    """
    hashed = token_hash(token)
    found = db.execute(_PARTICIPANT_BY_TOKEN, {"token_hash": hashed}).first()
    if found is not None:
        participant, days = found
        expires = invite_expires_at(db, participant=participant, settings=settings,
                                    days=_days_or_default(days, settings))
        return participant if expires >= utcnow() else None
    return _live_experimenter(db, hashed)
