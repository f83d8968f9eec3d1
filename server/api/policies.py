"""Trained policies and their files (ONNX, TorchScript, config, training curve, metrics)."""

from __future__ import annotations

from fastapi.responses import FileResponse
from sqlalchemy.orm import Session

from server.api.routing import resource_router
from server.deps import CurrentExperimenter, PrincipalDep, SessionDep, SettingsDep, owned
from server.errors import NotFound
from server.models import Policy
from server.schemas import Limit, Offset, PoliciesPublic, PolicyPublic
from server.services import listing, participants, policies, studies, training
from server.services.training import PolicyFile
from server.settings import Settings

router = resource_router(tag="policies")


def _policy_public(db: Session, settings: Settings, p: Policy) -> PolicyPublic:
    out = PolicyPublic.model_validate(p).model_copy(update=policies.provenance(db, p))
    out.files = list(training.policy_files(settings, p))
    return out


@router.get("/participants/{participant_id}/policies", response_model=PoliciesPublic)
def list_participant_policies(participant_id: int, db: SessionDep, settings: SettingsDep,
                              who: PrincipalDep, limit: Limit = 50, offset: Offset = 0):
    """List a participant's policies, oldest first (paginated)."""
    owned(who, participant_id)
    participants.get_participant(db, participant_id)
    rows, total = listing.list_policies(db, participant_id=participant_id, limit=limit,
                                        offset=offset)
    return PoliciesPublic(items=[_policy_public(db, settings, p) for p in rows], total=total,
                          limit=limit, offset=offset)


@router.get("/studies/{study_id}/policies", response_model=PoliciesPublic)
def list_study_policies(study_id: int, db: SessionDep, settings: SettingsDep,
                        _: CurrentExperimenter, limit: Limit = 50, offset: Offset = 0):
    """List a study's policies, oldest first (paginated)."""
    studies.get_study(db, study_id)
    rows, total = listing.list_policies(db, study_id=study_id, limit=limit, offset=offset)
    return PoliciesPublic(items=[_policy_public(db, settings, p) for p in rows], total=total,
                          limit=limit, offset=offset)


@router.get("/policies/{policy_id}", response_model=PolicyPublic)
def get_policy(policy_id: int, db: SessionDep, settings: SettingsDep, who: PrincipalDep):
    """Show a policy: its preset, variant options, provenance and which files exist."""
    return _policy_public(db, settings,
                          training.get_policy(db, policy_id, participant_id=who.scope))


# each file's media type, said (a guess from the name made policy.ts an MPEG stream)
FILE_TYPES = {"onnx": "application/octet-stream", "torchscript": "application/octet-stream",
              "config": "application/json", "plot": "image/png", "metrics": "text/csv"}


@router.get("/policies/{policy_id}/files/{name}", response_class=FileResponse,
            responses={200: {"description": "the file (onnx, torchscript: binary; config: "
                                            "JSON; plot: PNG; metrics: CSV)",
                             "content": {t: {"schema": {"type": "string", "format": "binary"}}
                                         for t in sorted(set(FILE_TYPES.values()))}}})
def get_policy_file(policy_id: int, name: PolicyFile,
                    db: SessionDep, settings: SettingsDep, who: PrincipalDep):
    """Download one of a policy's files."""
    p = training.get_policy(db, policy_id, participant_id=who.scope)
    path = training.policy_files(settings, p).get(name)
    if path is None:
        raise NotFound(f"policy {policy_id} has no {name} file")
    return FileResponse(path, filename=f"policy_{policy_id}_{path.name}",
                        media_type=FILE_TYPES[name])
