"""FastAPI dependencies as ``Annotated`` aliases: settings, DB session, who is calling."""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass
from typing import Annotated

from fastapi import Depends, Request
from fastapi.security import HTTPAuthorizationCredentials, HTTPBearer
from sqlalchemy.orm import Session

from server.db import session_factory
from server.errors import Forbidden, NotAuthenticated
from server.models import Experimenter, Participant
from server.services import accounts
from server.settings import Settings


def _settings(request: Request) -> Settings:
    return request.app.state.settings


SettingsDep = Annotated[Settings, Depends(_settings)]


def _db(settings: SettingsDep) -> Iterator[Session]:
    session = session_factory(settings.db_url)()
    try:
        yield session
    finally:
        session.rollback()  # anything a service did not commit is discarded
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


def _principal(db: SessionDep, settings: SettingsDep,
               creds: Annotated[HTTPAuthorizationCredentials | None,
                                Depends(_bearer)]) -> Principal:
    # (server.guards has already refused a bad token before any request body was read)
    if creds is None or not creds.credentials:
        raise NotAuthenticated(MISSING_TOKEN)
    who = accounts.principal_for_token(db, creds.credentials, settings)
    if isinstance(who, Experimenter):
        return Principal(experimenter=who)
    if isinstance(who, Participant):
        return Principal(participant=who)
    raise NotAuthenticated(INVALID_TOKEN)


PrincipalDep = Annotated[Principal, Depends(_principal)]


def _experimenter(principal: PrincipalDep) -> Principal:
    if principal.experimenter is None:
        raise Forbidden("this needs an experimenter login")
    return principal


CurrentExperimenter = Annotated[Principal, Depends(_experimenter)]


def owned(principal: Principal, participant_id: int) -> None:
    """403 unless the caller is an experimenter or this participant."""
    if not principal.may_access(participant_id):
        raise Forbidden("a participant's token gives access to their own data only")
