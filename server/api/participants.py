"""Participants: creation with an invite link, consent, withdrawal."""

from __future__ import annotations

from fastapi import Response

from server.api.routing import resource_router
from server.deps import CurrentExperimenter, PrincipalDep, SessionDep, SettingsDep, owned
from server.schemas import (
    ParticipantCreate,
    ParticipantCreated,
    ParticipantProgress,
    ParticipantPublic,
)
from server.services import participants

router = resource_router(tag="participants")


@router.post("/studies/{study_id}/participants", response_model=ParticipantCreated,
             status_code=201)
def create_participant(study_id: int, body: ParticipantCreate, db: SessionDep,
                       settings: SettingsDep, who: CurrentExperimenter):
    """Add a pseudonymous participant; the invite token and link are shown only here."""
    p, token = participants.create_participant(db, study_id=study_id, code=body.code,
                                               actor=who.actor)
    return ParticipantCreated(id=p.id, code=p.code, invite_token=token,
                              invite_url=participants.invite_url(settings, token))


@router.get("/studies/{study_id}/participants", response_model=list[ParticipantPublic])
def list_participants(study_id: int, db: SessionDep, _: CurrentExperimenter):
    """List a study's participants."""
    return participants.list_participants(db, study_id)


@router.get("/participants/{participant_id}", response_model=ParticipantPublic)
def get_participant(participant_id: int, db: SessionDep, who: PrincipalDep):
    """Show a participant (a participant sees only themselves)."""
    owned(who, participant_id)
    return participants.get_participant(db, participant_id)


@router.get("/participants/{participant_id}/progress", response_model=ParticipantProgress)
def get_progress(participant_id: int, db: SessionDep, who: PrincipalDep):
    """Show a participant's progress: kept demos per layout and scenario, questionnaires."""
    owned(who, participant_id)
    return participants.progress(db, participant=participants.get_participant(db,
                                                                               participant_id))


@router.post("/participants/{participant_id}/consent", response_model=ParticipantPublic)
def consent(participant_id: int, db: SessionDep, who: PrincipalDep):
    """Record the participant's consent (once; later calls keep the first time)."""
    owned(who, participant_id)
    return participants.record_consent(
        db, participant=participants.get_participant(db, participant_id), actor=who.actor)


@router.delete("/participants/{participant_id}", status_code=204)
def withdraw(participant_id: int, db: SessionDep, settings: SettingsDep,
             who: CurrentExperimenter) -> Response:
    """Withdraw a participant: delete all their rows and files (an audit event remains)."""
    participants.withdraw(db, participant_id=participant_id, settings=settings, actor=who.actor)
    return Response(status_code=204)
