"""Training jobs: queued by an experimenter, run by a worker, watched by epoch."""

from __future__ import annotations

from fastapi import status
from sqlalchemy.orm import Session

from server.api.routing import resource_router
from server.deps import CurrentExperimenter, PrincipalDep, SessionDep, SettingsDep, owned
from server.models import TrainingJob
from server.schemas import JobCreate, JobPublic, JobsPublic, Limit, Offset, Progress
from server.services import listing, participants, studies, training
from server.worker import enqueue_job

router = resource_router(tag="training")


def _job_public(db: Session, job: TrainingJob) -> JobPublic:
    policy = training.policy_of_job(db, job)
    return JobPublic(id=job.id, participant_id=job.participant_id, layout=job.layout,
                     preset=job.preset, status=job.status,
                     progress=Progress(epoch=job.epoch, total=job.total_epochs),
                     latest_metrics=training.latest_metrics(db, job),
                     policy_id=policy.id if policy else None, error=job.error,
                     worker=job.worker, created_at=job.created_at, started_at=job.started_at,
                     finished_at=job.finished_at)


@router.post("/participants/{participant_id}/training-jobs", response_model=JobPublic,
             status_code=status.HTTP_202_ACCEPTED)
def create_job(participant_id: int, body: JobCreate, db: SessionDep, settings: SettingsDep,
               who: CurrentExperimenter):
    """Queue training on the participant's kept demonstrations in one layout."""
    job = training.create_job(db, participant=participants.get_participant(db, participant_id),
                              layout=body.layout, preset_name=body.preset,
                              overrides=body.overrides, actor=who.actor)
    enqueue_job(settings, job.id)  # after the commit: a worker always finds the row
    return _job_public(db, job)


@router.get("/participants/{participant_id}/training-jobs", response_model=JobsPublic)
def list_participant_jobs(participant_id: int, db: SessionDep, who: PrincipalDep,
                          limit: Limit = 50, offset: Offset = 0):
    """List a participant's training jobs, oldest first (paginated)."""
    owned(who, participant_id)
    participants.get_participant(db, participant_id)
    rows, total = listing.list_jobs(db, participant_id=participant_id, limit=limit,
                                    offset=offset)
    return JobsPublic(items=[_job_public(db, j) for j in rows], total=total, limit=limit,
                      offset=offset)


@router.get("/studies/{study_id}/training-jobs", response_model=JobsPublic)
def list_study_jobs(study_id: int, db: SessionDep, _: CurrentExperimenter,
                    limit: Limit = 50, offset: Offset = 0):
    """List a study's training jobs, oldest first (paginated)."""
    studies.get_study(db, study_id)
    rows, total = listing.list_jobs(db, study_id=study_id, limit=limit, offset=offset)
    return JobsPublic(items=[_job_public(db, j) for j in rows], total=total, limit=limit,
                      offset=offset)


@router.get("/training-jobs/{job_id}", response_model=JobPublic)
def get_job(job_id: int, db: SessionDep, who: PrincipalDep):
    """Show a job: status, progress, latest metrics and its policy once done."""
    return _job_public(db, training.get_job(db, job_id, participant_id=who.scope))


@router.get("/training-jobs/{job_id}/metrics")
def get_job_metrics(job_id: int, db: SessionDep, who: PrincipalDep) -> list[dict]:
    """List a job's metrics, one row per finished epoch."""
    return training.job_metrics(db, training.get_job(db, job_id, participant_id=who.scope))


@router.post("/training-jobs/{job_id}/cancel", response_model=JobPublic)
def cancel_job(job_id: int, db: SessionDep, who: CurrentExperimenter):
    """Cancel a job: a queued one at once, a running one after its current epoch."""
    job = training.cancel_job(db, job=training.get_job(db, job_id), actor=who.actor)
    return _job_public(db, job)
