"""A participant's sessions: demonstration, evaluation, real robot."""

from __future__ import annotations

from server.api.routing import resource_router
from server.deps import PrincipalDep, SessionDep, owned
from server.schemas import Limit, Offset, SessionCreate, SessionPublic, SessionsPublic
from server.services import participants, sessions

router = resource_router("/participants/{participant_id}/sessions", tag="sessions")


@router.post("", response_model=SessionPublic, status_code=201)
def start_session(participant_id: int, body: SessionCreate, db: SessionDep, who: PrincipalDep):
    """Start a session of the given kind."""
    owned(who, participant_id)
    return sessions.start_session(
        db, participant=participants.get_participant(db, participant_id), kind=body.kind)


@router.get("", response_model=SessionsPublic)
def list_sessions(participant_id: int, db: SessionDep, who: PrincipalDep,
                  limit: Limit = 50, offset: Offset = 0):
    """List a participant's sessions, oldest first (paginated)."""
    owned(who, participant_id)
    rows, total = sessions.list_sessions(
        db, participant=participants.get_participant(db, participant_id), limit=limit,
        offset=offset)
    return SessionsPublic(items=[SessionPublic.model_validate(s) for s in rows], total=total,
                          limit=limit, offset=offset)


@router.post("/{session_id}/end", response_model=SessionPublic)
def end_session(participant_id: int, session_id: int, db: SessionDep, who: PrincipalDep):
    """End a session (ending it again keeps the first end time)."""
    owned(who, participant_id)
    return sessions.end_session(
        db, participant=participants.get_participant(db, participant_id), session_id=session_id)
