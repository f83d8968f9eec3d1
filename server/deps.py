"""FastAPI dependencies as ``Annotated`` aliases: settings, DB session, who is calling."""

from __future__ import annotations

from collections.abc import AsyncIterator
from dataclasses import dataclass
from typing import Annotated

import anyio
from fastapi import Depends, Request
from fastapi.security import HTTPAuthorizationCredentials, HTTPBearer
from sqlalchemy.orm import Session
from starlette.concurrency import run_in_threadpool

from server.db import session_factory
from server.errors import Forbidden, NotAuthenticated
from server.models import Experimenter, Participant
from server.security import token_hash
from server.services import accounts
from server.settings import Settings


def _settings(request: Request) -> Settings:
    return request.app.state.settings


SettingsDep = Annotated[Settings, Depends(_settings)]


async def _db(request: Request) -> AsyncIterator[Session]:
    """The request's session. (decision) An async dependency: making a session does no I/O,
    and closing one whose work was committed does none either, so neither needs a hop to a
    worker thread (a sync generator dependency makes two per request; issue 19 item 14). A
    session left inside a transaction is rolled back in a worker thread, as that talks to the
    database. The settings are read from the app, not through :data:`SettingsDep`: FastAPI
    solves a dependency's own dependencies again at each place it is used, cached or not, and
    the session is used by study access, the caller and the route."""
    session = session_factory(request.app.state.settings.db_url)()
    try:
        yield session
    finally:
        # anything a service did not commit is discarded
        if session.in_transaction():
            with anyio.CancelScope(shield=True):  # a request cancelled still hands it back
                await run_in_threadpool(_discard, session)
        else:
            session.close()


def _discard(session: Session) -> None:
    try:
        session.rollback()
    finally:
        session.close()


SessionDep = Annotated[Session, Depends(_db)]
_bearer = HTTPBearer(auto_error=False, description="experimenter token or invite token")


@dataclass(frozen=True)
class Principal:
    """Who is calling: an experimenter (any study) or one participant (own data only)."""

    experimenter: Experimenter | None = None
    participant: Participant | None = None

    @property
    def actor(self) -> str:
        if self.experimenter is not None:
            return f"experimenter:{self.experimenter.id}"
        return f"participant:{self.participant.id}"

    @property
    def scope(self) -> int | None:
        """The one participant whose data this caller may reach; None for an experimenter."""
        return None if self.experimenter is not None else self.participant.id

    def may_access(self, participant_id: int) -> bool:
        return self.experimenter is not None or (
            self.participant is not None and self.participant.id == participant_id)


MISSING_TOKEN = "missing bearer token (Authorization: Bearer <token>)"
INVALID_TOKEN = "invalid or expired token"  # revoked tokens included


# Where :class:`server.guards.RequestGuard` leaves whom it found a request's token to belong to
# (``(token hash, the Experimenter or Participant row)``), so that the route does not look the
# token up again.
CALLER_STATE = "navstudy.caller"


async def _caller(request: Request, db: SessionDep,
                  creds: Annotated[HTTPAuthorizationCredentials | None, Depends(_bearer)]
                  ) -> Experimenter | Participant | None:
    """Whoever the request's token belongs to (None: no token, or not a live one).

    Resolved once per request: study access (:mod:`server.api.routing`), the principal and the
    route all get this one answer (FastAPI caches a dependency within a request). Where the
    guard has just checked the token (every request with a body), the row it loaded is taken
    into this request's session as it is (``merge(load=False)``): no query and no hop to a
    worker thread (issue 19 item 14: a stroke made three lookups, then one and a load by key).
    (decision) A participant withdrawn between the guard and here is then found by the route's
    own reads or writes, as one withdrawn while the stroke is processed is. Without the guard's
    answer (requests without a body) the token is looked up in a worker thread.
    """
    if creds is None or not creds.credentials:
        return None
    known = request.scope.get("state", {}).get(CALLER_STATE)
    if known is not None and known[0] == token_hash(creds.credentials):
        return db.merge(known[1], load=False)
    return await run_in_threadpool(accounts.principal_for_token, db, creds.credentials,
                                   request.app.state.settings)


CallerDep = Annotated[Experimenter | Participant | None, Depends(_caller)]


async def _principal(who: CallerDep,
                     creds: Annotated[HTTPAuthorizationCredentials | None,
                                      Depends(_bearer)]) -> Principal:
    # (server.guards has already refused a bad token before any request body was read)
    # async: no database work left here, so no hop to a worker thread
    if creds is None or not creds.credentials:
        raise NotAuthenticated(MISSING_TOKEN)
    if isinstance(who, Experimenter):
        return Principal(experimenter=who)
    if isinstance(who, Participant):
        return Principal(participant=who)
    raise NotAuthenticated(INVALID_TOKEN)


PrincipalDep = Annotated[Principal, Depends(_principal)]


async def _experimenter(principal: PrincipalDep) -> Principal:
    if principal.experimenter is None:
        raise Forbidden("this needs an experimenter login")
    return principal


CurrentExperimenter = Annotated[Principal, Depends(_experimenter)]


def owned(principal: Principal, participant_id: int) -> None:
    """403 unless the caller is an experimenter or this participant."""
    if not principal.may_access(participant_id):
        raise Forbidden("a participant's token gives access to their own data only")
