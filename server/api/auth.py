"""Experimenter login and logout, token revocation, and a study's invite lifetime."""

from __future__ import annotations

from fastapi import Request, Response
from pydantic import BaseModel, ConfigDict, Field

from server.api.routing import resource_router
from server.deps import CurrentExperimenter, SessionDep, SettingsDep
from server.schemas import LoginRequest, TokenPublic
from server.services import accounts, studies

router = resource_router("/auth", tag="auth")


# (the schemas of these few auth routes live beside them, not in server.schemas)
class RevokeRequest(BaseModel):
    model_config = ConfigDict(extra="forbid")
    username: str = Field(min_length=1, max_length=100, description="whose tokens to revoke")


class RevokedPublic(BaseModel):
    username: str
    revoked: int = Field(ge=0, description="how many live or expired tokens were removed")


class InviteLifetime(BaseModel):
    model_config = ConfigDict(extra="forbid")
    days: float = Field(gt=0, le=3650, allow_inf_nan=False,
                        description="days an invite link lives, from the participant's creation")


@router.post("/login", response_model=TokenPublic)
def login(body: LoginRequest, db: SessionDep, settings: SettingsDep, request: Request,
          response: Response) -> TokenPublic:
    """Log in with username and password; returns a bearer token that expires."""
    # (decision) the client is the connecting address; a proxy in front should be the one
    # place that throttles by the original address, since a forwarded header can be forged
    client = request.client.host if request.client else "unknown"
    return TokenPublic(token=accounts.login(db, username=body.username, password=body.password,
                                            settings=settings, client=client))


@router.post("/logout", status_code=204, response_class=Response)
def logout(who: CurrentExperimenter, db: SessionDep, request: Request) -> Response:
    """Revoke the token of this request (it stops working at once)."""
    token = request.headers["authorization"].partition(" ")[2].strip()
    accounts.logout(db, token=token)
    return Response(status_code=204)


@router.post("/revoke", response_model=RevokedPublic)
def revoke(body: RevokeRequest, who: CurrentExperimenter, db: SessionDep) -> RevokedPublic:
    """An admin revokes every token of an experimenter account (e.g. a lost laptop)."""
    n = accounts.revoke_tokens(db, admin=who.experimenter, username=body.username)
    return RevokedPublic(username=body.username, revoked=n)


@router.get("/studies/{study_id}/invite-lifetime", response_model=InviteLifetime)
def get_invite_lifetime(study_id: int, _: CurrentExperimenter, db: SessionDep,
                        settings: SettingsDep) -> InviteLifetime:
    """How long this study's invite links live (days from each participant's creation)."""
    studies.get_study(db, study_id)
    return InviteLifetime(days=accounts.invite_lifetime_days(db, study_id=study_id,
                                                             settings=settings))


@router.put("/studies/{study_id}/invite-lifetime", response_model=InviteLifetime)
def set_invite_lifetime(study_id: int, body: InviteLifetime, who: CurrentExperimenter,
                        db: SessionDep) -> InviteLifetime:
    """Set how long this study's invite links live; it should span both appointments."""
    study = studies.get_study(db, study_id)
    return InviteLifetime(days=accounts.set_invite_lifetime(db, study=study, days=body.days,
                                                            actor=who.actor))
