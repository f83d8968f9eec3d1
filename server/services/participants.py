"""Participants: pseudonymous codes, invite tokens and links, consent, withdrawal."""

from __future__ import annotations

import hashlib
import re
import shutil
from pathlib import Path

from sqlalchemy import Table, and_, delete, func, or_, select
from sqlalchemy.exc import IntegrityError
from sqlalchemy.orm import Session

from server.errors import Conflict, Invalid
from server.models import (
    AuditEvent,
    Base,
    Demonstration,
    Participant,
    Policy,
    Study,
    SurveyResponse,
    TrainingJob,
    utcnow,
)
from server.models.withdrawal import Withdrawal
from server.security import new_token, token_hash
from server.services.audit import audit
from server.services.backup import WithdrawalRecord, journal_withdrawal, truncate_wal
from server.services.lookup import get_or_404
from server.services.studies import get_study
from server.services.training import job_dir
from server.settings import Settings
from sim.layout import LayoutError, get_layout

CODE_RE = re.compile(r"^[A-Za-z0-9_-]{1,32}$")


def _next_code(db: Session, study: Study) -> str:
    """The next unused code P01, P02, ...; a withdrawn participant's code is never reused (an
    older export's P02 must not become someone else)."""
    n = study.codes_issued
    while True:
        n += 1
        code = f"P{n:02d}"
        if not db.scalar(select(Participant).where(Participant.study_id == study.id,
                                                   Participant.code == code)) \
                and not _code_withdrawn(db, study.id, code):
            study.codes_issued = n
            return code


def create_participant(db: Session, *, study_id: int, code: str | None = None,
                       actor: str) -> tuple[Participant, str]:
    """A pseudonymous participant and their invite token (returned once, stored hashed)."""
    study = get_study(db, study_id)
    if code is not None and not CODE_RE.fullmatch(code):
        raise Invalid("code: 1-32 letters, digits, _ or - (a pseudonym such as P07, no names)")
    if code is not None and _code_withdrawn(db, study_id, code):
        # (decision) an explicitly chosen code is never given to a second person either: an
        # older export's row of that code must keep meaning the one who withdrew
        raise Conflict(f"code {code!r} belonged to a withdrawn participant of study "
                       f"{study_id}; choose another")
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
    return get_or_404(db, Participant, participant_id)


def invite_url(settings: Settings, token: str) -> str:
    """The scene URL that opens the session for exactly this participant (token in the path)."""
    base = settings.scene_url.rstrip("/")
    ws = base.replace("http://", "ws://").replace("https://", "wss://")
    return f"{base}/?websocket={ws}/p/{token}"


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


def code_hash(study_id: int, code: str) -> str:
    """The one-way hash a withdrawal keeps of a participant's code (to refuse it to anyone
    else), never the code itself."""
    return hashlib.sha256(f"navstudy-code:{study_id}:{code}".encode()).hexdigest()


def _code_withdrawn(db: Session, study_id: int, code: str) -> bool:
    return db.scalar(select(Withdrawal.id).where(
        Withdrawal.study_id == study_id,
        Withdrawal.code_hash == code_hash(study_id, code))) is not None


def _their_tables() -> list[Table]:
    """Every table with a participant_id (any models module's)."""
    return [t for t in Base.metadata.sorted_tables if "participant_id" in t.c]


def delete_participant_rows(db: Session, *, participant_id: int,
                            settings: Settings) -> list[Path]:
    """Delete (in the current transaction) every row of the participant and every audit event
    that names them: done by them, or about one of their records (an audit event's
    ``record_type`` is its record's table name). Returns their directories, to be removed
    after the commit."""
    tables = _their_tables()
    ids = {t.name: list(db.scalars(select(t.c.id).where(t.c.participant_id == participant_id)))
           for t in tables}
    dirs = [settings.data_dir / d for d in db.scalars(
        select(Policy.directory).where(Policy.participant_id == participant_id))]
    dirs += [job_dir(settings, j) for j in ids[TrainingJob.__tablename__]]
    db.execute(delete(AuditEvent).where(or_(
        AuditEvent.actor == f"participant:{participant_id}",
        and_(AuditEvent.record_type == "participant", AuditEvent.record_id == participant_id),
        *(and_(AuditEvent.record_type == name, AuditEvent.record_id.in_(rows))
          for name, rows in ids.items() if rows))))
    for t in reversed(tables):  # children before parents
        db.execute(delete(t).where(t.c.participant_id == participant_id))
    db.execute(delete(Participant).where(Participant.id == participant_id))
    return dirs


def withdraw(db: Session, *, participant_id: int, settings: Settings, actor: str) -> None:
    """Delete every row and file of a participant; keep a withdrawal record and one audit
    event, neither with personal data.

    What remains, exactly (tests/server/test_withdrawal_traces.py checks nothing else does):

    - one ``withdrawal`` row: the participant's row id, the study id, a hash of the code;
      restore re-applies the withdrawal from it (and from the journal line of the same three
      values, :func:`server.services.backup.journal_withdrawal`);
    - one audit event ``participant.withdraw`` (actor: the experimenter; record: the
      withdrawal row; detail: the study id and how many jobs went). Every other audit event
      done by the participant or about their records is deleted.

    Rows go in one transaction; then SQLite's write-ahead log is checkpointed and truncated
    (``secure_delete`` has already overwritten the freed pages of the database file, see
    :mod:`server.db`), and the directories are removed (a crash in between leaves only
    orphaned files, which no row references any more).
    """
    p = get_participant(db, participant_id)
    study_id, code = p.study_id, p.code
    jobs = len(db.scalars(select(TrainingJob.id).where(
        TrainingJob.participant_id == participant_id)).all())
    db.expunge(p)
    dirs = delete_participant_rows(db, participant_id=participant_id, settings=settings)
    record = Withdrawal(withdrawn_participant_id=participant_id, study_id=study_id,
                        code_hash=code_hash(study_id, code))
    db.add(record)
    db.flush()
    audit(db, actor=actor, action="participant.withdraw", record_type="withdrawal",
          record_id=record.id, detail={"study_id": study_id, "jobs": jobs})
    journal_withdrawal(settings, record)  # durable before the commit acknowledges it
    db.commit()
    truncate_wal(db)
    for d in dirs:
        shutil.rmtree(d, ignore_errors=True)


def reapply_withdrawal(db: Session, *, record: WithdrawalRecord, settings: Settings) -> None:
    """Apply a withdrawal again to a restored database that predates it: the same deletions,
    the same record, one audit event by the restore."""
    dirs = delete_participant_rows(db, participant_id=record.participant_id, settings=settings)
    row = Withdrawal(withdrawn_participant_id=record.participant_id, study_id=record.study_id,
                     code_hash=record.code_hash)
    db.add(row)
    db.flush()
    audit(db, actor="system:restore", action="participant.withdraw", record_type="withdrawal",
          record_id=row.id, detail={"study_id": record.study_id, "reapplied": True})
    db.commit()
    truncate_wal(db)
    for d in dirs:
        shutil.rmtree(d, ignore_errors=True)


def progress(db: Session, *, participant: Participant) -> dict:
    """Where a participant stands: kept and discarded demos per layout and scenario (the study's
    layouts, in order), the questionnaires answered, the demographics."""
    from server.services.membership import options
    from study.protocol import study_layouts

    need = participant.study.demos_per_scenario
    counts: dict[tuple[str, int, bool], int] = {
        (layout, scenario, kept): n for layout, scenario, kept, n in db.execute(
            select(Demonstration.layout, Demonstration.scenario, Demonstration.kept,
                   func.count()).where(Demonstration.participant_id == participant.id)
            .group_by(Demonstration.layout, Demonstration.scenario, Demonstration.kept))}
    chosen = options(db, study_id=participant.study_id).layouts
    layouts = list(study_layouts(chosen))
    if not chosen:
        # (decision) A study that chose no layouts also lists any other layout drawn in (a
        # file renamed since), as before; one that chose some counts only those: its plan.
        layouts += sorted({k[0] for k in counts} - set(layouts))
    out = []
    for name in layouts:
        try:
            n_scenarios = len(get_layout(name).scenarios)
        except LayoutError:  # a layout file removed since: its scenarios as drawn
            n_scenarios = 1 + max((k[1] for k in counts if k[0] == name), default=-1)
        scenarios = [{"scenario": s, "kept": counts.get((name, s, True), 0),
                      "discarded": counts.get((name, s, False), 0)} for s in range(n_scenarios)]
        for s in scenarios:
            s["needed"] = max(0, need - s["kept"])
        out.append({"layout": name, "scenarios": scenarios,
                    "complete": all(s["needed"] == 0 for s in scenarios)})
    answered = [{"questionnaire": q, "condition": c, "answers": n} for q, c, n in db.execute(
        select(SurveyResponse.questionnaire, SurveyResponse.condition, func.count())
        .where(SurveyResponse.participant_id == participant.id)
        .group_by(SurveyResponse.questionnaire, SurveyResponse.condition)
        .order_by(func.min(SurveyResponse.id)))]
    return {"participant_id": participant.id, "demos_per_scenario": need, "layouts": out,
            "questionnaires": answered, "demographics": participant.demographics is not None}
