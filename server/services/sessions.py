"""A participant's sessions (demonstration, evaluation, real robot): start, end, look up."""

from __future__ import annotations

from sqlalchemy import select
from sqlalchemy.orm import Session

from server.errors import Invalid
from server.models import Participant, SessionKind, StudySession, utcnow
from server.services.lookup import get_or_404


def start_session(db: Session, *, participant: Participant, kind: str) -> StudySession:
    try:
        kind = SessionKind(kind)
    except ValueError:
        *first, last = SessionKind
        raise Invalid(f"kind: must be {', '.join(first)} or {last}") from None
    s = StudySession(participant_id=participant.id, kind=kind)
    db.add(s)
    db.commit()
    return s


def get_session(db: Session, session_id: int, *, participant: Participant) -> StudySession:
    """The participant's own session ``session_id`` (another's is not found)."""
    return get_or_404(db, StudySession, session_id, what="session",
                      participant_id=participant.id)


def end_session(db: Session, *, participant: Participant, session_id: int) -> StudySession:
    s = get_session(db, session_id, participant=participant)
    if s.ended_at is None:
        s.ended_at = utcnow()
        db.commit()
    return s


def list_sessions(db: Session, *, participant: Participant, limit: int,
                  offset: int) -> tuple[list[StudySession], int]:
    """A participant's sessions, oldest first, one page."""
    from server.services.listing import paginate

    q = select(StudySession).where(StudySession.participant_id == participant.id) \
        .order_by(StudySession.id)
    return paginate(db, q, limit=limit, offset=offset)
