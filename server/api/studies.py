"""Studies (experimenters only)."""

from __future__ import annotations

from server.api.routing import resource_router
from server.deps import CurrentExperimenter, PrincipalDep, SessionDep, owned
from server.schemas import DemographicsCreate, DemographicsPublic, StudyCreate, StudyPublic
from server.services import demographics, membership, studies
from study.questionnaires import DEMOGRAPHICS

router = resource_router("/studies", tag="studies")


@router.post("", response_model=StudyPublic, status_code=201)
def create_study(body: StudyCreate, db: SessionDep, who: CurrentExperimenter):
    """Create a study: unique name, 3-5 kept demos per scenario, its jobs' preset (paper)."""
    return membership.create_study(db, experimenter=who.experimenter, name=body.name,
                                   description=body.description,
                                   demos_per_scenario=body.demos_per_scenario,
                                   training_preset=body.training_preset,
                                   scene_order=body.scene_order)


@router.get("", response_model=list[StudyPublic])
def list_studies(db: SessionDep, who: CurrentExperimenter):
    """List the studies the caller is a member of (an admin: every study), oldest first."""
    return membership.visible_studies(db, experimenter=who.experimenter)


@router.get("/{study_id}", response_model=StudyPublic)
def get_study(study_id: int, db: SessionDep, _: CurrentExperimenter):
    """Show one study."""
    return studies.get_study(db, study_id)


@router.get("/{study_id}/demographics-form")
def demographics_form(study_id: int, db: SessionDep, _: PrincipalDep) -> dict:
    """The demographics questionnaire: its items and their options."""
    studies.get_study(db, study_id)
    return DEMOGRAPHICS.to_dict()


@router.put("/{study_id}/participants/{participant_id}/demographics",
            response_model=DemographicsPublic)
def put_demographics(study_id: int, participant_id: int, body: DemographicsCreate,
                     db: SessionDep, who: PrincipalDep):
    """Store a participant's demographics (each item one of its options)."""
    owned(who, participant_id)
    p = demographics.participant_of_study(db, study_id=study_id, participant_id=participant_id)
    p = demographics.record_demographics(db, participant=p, answers=body.answers,
                                         actor=who.actor)
    return DemographicsPublic(participant_id=p.id, demographics=p.demographics)


@router.get("/{study_id}/participants/{participant_id}/demographics",
            response_model=DemographicsPublic)
def get_demographics(study_id: int, participant_id: int, db: SessionDep, who: PrincipalDep):
    """Show a participant's demographics (None until given)."""
    owned(who, participant_id)
    p = demographics.participant_of_study(db, study_id=study_id, participant_id=participant_id)
    return DemographicsPublic(participant_id=p.id, demographics=p.demographics)
