"""Services for studies, experimenters, participants and the audit log.

Services hold the logic and all queries; routers only translate HTTP. Every function takes the
session and keyword-only arguments, raises :mod:`server.errors` types, and commits itself when
it changes something, so "saved" is never said before the data is in the database.
"""

from __future__ import annotations

import re
import shutil
from datetime import timedelta
from pathlib import Path

from sqlalchemy import delete, select
from sqlalchemy.exc import IntegrityError
from sqlalchemy.orm import Session

from server.errors import Conflict, Invalid, NotAuthenticated, NotFound
from server.models import (
    ApiToken,
    AuditEvent,
    Demonstration,
    Experimenter,
    Participant,
    Policy,
    Study,
    StudySession,
    SurveyResponse,
    TrainingJob,
    utcnow,
)
from server.security import hash_password, new_token, token_hash, verify_password
from server.settings import Settings

CODE_RE = re.compile(r"^[A-Za-z0-9_-]{1,32}$")


# -- audit ----------------------------------------------------------------------------------
def audit(db: Session, *, actor: str, action: str, record_type: str,
          record_id: int | None = None, detail: dict | None = None) -> None:
    """Add an audit event to the current transaction (no personal data in ``detail``)."""
    db.add(AuditEvent(actor=actor, action=action, record_type=record_type, record_id=record_id,
                      detail=detail))


# -- experimenters --------------------------------------------------------------------------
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


def login(db: Session, *, username: str, password: str, settings: Settings) -> str:
    """Check the password and return a new bearer token (stored hashed, expiring)."""
    exp = db.scalar(select(Experimenter).where(Experimenter.username == username))
    if exp is None or not verify_password(password, exp.password_hash):
        raise NotAuthenticated("wrong username or password")
    token = new_token()
    db.add(ApiToken(experimenter_id=exp.id, token_hash=token_hash(token),
                    expires_at=utcnow() + timedelta(hours=settings.token_ttl_hours)))
    audit(db, actor=f"experimenter:{exp.id}", action="auth.login", record_type="experimenter",
          record_id=exp.id)
    db.commit()
    return token


def experimenter_for_token(db: Session, token: str) -> Experimenter | None:
    row = db.scalar(select(ApiToken).where(ApiToken.token_hash == token_hash(token)))
    if row is None or (row.expires_at is not None and row.expires_at < utcnow()):
        return None
    return db.get(Experimenter, row.experimenter_id)


# -- studies --------------------------------------------------------------------------------
def create_study(db: Session, *, name: str, description: str = "", demos_per_pair: int = 3,
                 actor: str) -> Study:
    name = name.strip()
    if not name:
        raise Invalid("name: must not be empty")
    if not 3 <= demos_per_pair <= 5:
        raise Invalid("demos_per_pair: must be 3, 4 or 5 (the paper's range)")
    if db.scalar(select(Study).where(Study.name == name)):
        raise Conflict(f"a study named {name!r} already exists")
    study = Study(name=name, description=description, demos_per_pair=demos_per_pair)
    db.add(study)
    db.flush()
    audit(db, actor=actor, action="study.create", record_type="study", record_id=study.id)
    db.commit()
    return study


def list_studies(db: Session) -> list[Study]:
    return list(db.scalars(select(Study).order_by(Study.id)))


def get_study(db: Session, study_id: int) -> Study:
    study = db.get(Study, study_id)
    if study is None:
        raise NotFound(f"study {study_id} not found")
    return study


# -- participants ---------------------------------------------------------------------------
def _next_code(db: Session, study: Study) -> str:
    """The next unused code P01, P02, ...; a withdrawn participant's code is never reused (an
    older export's P02 must not become someone else)."""
    n = study.codes_issued
    while True:
        n += 1
        code = f"P{n:02d}"
        if not db.scalar(select(Participant).where(Participant.study_id == study.id,
                                                   Participant.code == code)):
            study.codes_issued = n
            return code


def create_participant(db: Session, *, study_id: int, code: str | None = None,
                       actor: str) -> tuple[Participant, str]:
    """A pseudonymous participant and their invite token (returned once, stored hashed)."""
    study = get_study(db, study_id)
    if code is not None and not CODE_RE.fullmatch(code):
        raise Invalid("code: 1-32 letters, digits, _ or - (a pseudonym such as P07, no names)")
    code = code or _next_code(db, study)
    token = new_token()
    participant = Participant(study_id=study_id, code=code, invite_token_hash=token_hash(token))
    db.add(participant)
    try:
        db.flush()
    except IntegrityError:
        db.rollback()
        raise Conflict(f"study {study_id} already has a participant {code!r}") from None
    audit(db, actor=actor, action="participant.create", record_type="participant",
          record_id=participant.id)
    db.commit()
    return participant, token


def list_participants(db: Session, study_id: int) -> list[Participant]:
    get_study(db, study_id)
    return list(db.scalars(select(Participant).where(Participant.study_id == study_id)
                           .order_by(Participant.id)))


def get_participant(db: Session, participant_id: int) -> Participant:
    p = db.get(Participant, participant_id)
    if p is None:
        raise NotFound(f"participant {participant_id} not found")
    return p


def new_invite_token(db: Session, *, participant: Participant) -> str:
    """Replace a participant's invite token (the old link stops working)."""
    token = new_token()
    participant.invite_token_hash = token_hash(token)
    db.commit()
    return token


def participant_for_token(db: Session, token: str) -> Participant | None:
    """The participant an invite token belongs to (withdrawn participants no longer exist)."""
    return db.scalar(select(Participant).where(
        Participant.invite_token_hash == token_hash(token)))


def record_consent(db: Session, *, participant: Participant,
                   actor: str | None = None) -> Participant:
    if participant.consent_at is None:
        participant.consent_at = utcnow()
        audit(db, actor=actor or f"participant:{participant.id}", action="participant.consent",
              record_type="participant", record_id=participant.id)
        db.commit()
    return participant


def withdraw(db: Session, *, participant_id: int, settings: Settings, actor: str) -> None:
    """Delete every row and file of a participant; keep an audit event without personal data.

    Rows go in one transaction; policy directories are removed after the commit (a crash in
    between leaves only orphaned files, which ``policy_dirs_of`` would no longer reference).
    """
    p = get_participant(db, participant_id)
    dirs = [settings.data_dir / d for d in db.scalars(
        select(Policy.directory).where(Policy.participant_id == p.id))]
    job_ids = list(db.scalars(select(TrainingJob.id).where(TrainingJob.participant_id == p.id)))
    dirs += [job_dir(settings, j) for j in job_ids]
    for model in (SurveyResponse, Policy, Demonstration, TrainingJob, StudySession):
        db.execute(delete(model).where(model.participant_id == p.id))
    study_id = p.study_id
    db.delete(p)
    audit(db, actor=actor, action="participant.withdraw", record_type="participant",
          record_id=participant_id, detail={"study_id": study_id, "jobs": len(job_ids)})
    db.commit()
    for d in dirs:
        shutil.rmtree(d, ignore_errors=True)


def job_dir(settings: Settings, job_id: int) -> Path:
    """Where a training job keeps its checkpoint and, when done, its policy files."""
    return settings.policy_dir / f"job_{job_id:06d}"


# -- sessions -------------------------------------------------------------------------------
def start_session(db: Session, *, participant: Participant, kind: str) -> StudySession:
    if kind not in ("demonstration", "evaluation", "real_robot"):
        raise Invalid("kind: must be demonstration, evaluation or real_robot")
    s = StudySession(participant_id=participant.id, kind=kind)
    db.add(s)
    db.commit()
    return s


def end_session(db: Session, *, participant: Participant, session_id: int) -> StudySession:
    s = db.get(StudySession, session_id)
    if s is None or s.participant_id != participant.id:
        raise NotFound(f"session {session_id} not found")
    if s.ended_at is None:
        s.ended_at = utcnow()
        db.commit()
    return s
