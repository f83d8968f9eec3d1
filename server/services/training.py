"""Training jobs: create, cancel, inspect, and run (the queue task's body).

The job row is the single source of truth for status, progress and metrics; the queue task only
says "run job N". :func:`run_job` claims the job atomically (so a duplicate enqueue or a second
worker is harmless), trains with the trainer API, writes progress and metrics every epoch,
honours cancel, and stores the policy. A killed worker leaves the job ``running`` with a stale
heartbeat (or a dead pid); :func:`server.worker.recover` re-enqueues it and training resumes from
its last checkpoint.
"""

from __future__ import annotations

import logging
import os
import socket
import subprocess
from datetime import timedelta
from pathlib import Path
from typing import Literal

import psutil
from sqlalchemy import select, update
from sqlalchemy.orm import Session, object_session

from server.errors import Conflict, Invalid
from server.models import (
    FINAL_STATUSES,
    EpochMetric,
    JobStatus,
    Participant,
    Policy,
    TrainingJob,
    utcnow,
)
from server.services.audit import audit
from server.services.demos import demo_set
from server.services.lookup import get_or_404
from server.services.storage import write_back
from server.settings import Settings
from sim.layout import LayoutError, get_layout
from trainer.config import PRESETS, preset
from trainer.rundir import RunFile

# (decision) A running job's worker writes its heartbeat every 10 s (and at every epoch); a
# worker whose heartbeat is 60 s old (six missed beats) counts as dead, and its job moves on to
# another worker, which resumes it from the checkpoint in the database. On the worker's own host
# a dead process is seen at once (its pid); on other hosts only the heartbeat tells.
HEARTBEAT_EVERY = timedelta(seconds=10)
STALE_AFTER = timedelta(seconds=60)
log = logging.getLogger("navstudy.worker")
_UNFINISHED = (JobStatus.QUEUED, JobStatus.RUNNING)
POLICY_FILES = {"onnx": RunFile.ONNX, "torchscript": RunFile.TORCHSCRIPT,
                "config": RunFile.CONFIG, "plot": RunFile.CURVE, "metrics": RunFile.METRICS}
# what a finished job stores in the database (with its last checkpoint): the files a client
# downloads, and the demo set that loading the policy for episodes needs
STORED_POLICY_FILES = (*POLICY_FILES.values(), RunFile.DEMOS)
PolicyFile = Literal[tuple(POLICY_FILES)]  # the names a client asks for


def worker_id() -> str:
    return f"{socket.gethostname()}:{os.getpid()}"


def job_dir(settings: Settings, job_id: int) -> Path:
    """Where a training job keeps its checkpoint and, when done, its policy files."""
    return settings.policy_dir / f"job_{job_id:06d}"


def code_version() -> str:
    try:
        out = subprocess.run(["git", "rev-parse", "--short", "HEAD"], capture_output=True,
                             text=True, timeout=5, cwd=os.path.dirname(__file__))
        return out.stdout.strip() or "unknown"
    except (OSError, subprocess.SubprocessError):
        return "unknown"


def check_preset(name: str, *, field: str) -> str:
    """``name`` if it is a training preset, else a 422 naming ``field`` and the presets."""
    if name not in PRESETS:
        raise Invalid(f"{field}: unknown preset {name!r}; available: {', '.join(PRESETS)}")
    return name


# -- API side -------------------------------------------------------------------------------
def create_job(db: Session, *, participant: Participant, layout: str,
               preset_name: str | None = None, overrides: dict | None = None,
               actor: str) -> TrainingJob:
    """Validate and store a queued job (the caller enqueues it after this commit).

    A job that names no preset inherits its study's (``Study.training_preset``), so every
    policy of a study is trained alike unless the experimenter says otherwise.
    """
    if preset_name is None:
        preset_name = participant.study.training_preset
    try:
        get_layout(layout)
    except LayoutError as err:
        raise Invalid(f"layout: {err}") from None
    check_preset(preset_name, field="preset")
    try:
        config = preset(preset_name, overrides or {})
    except (ValueError, TypeError) as err:
        raise Invalid(f"overrides: {err}") from None
    demo_set(db, participant=participant, layout=layout)  # 422 when there are no kept demos
    job = TrainingJob(participant_id=participant.id, layout=layout, preset=preset_name,
                      config=config.to_dict(), total_epochs=config.epochs)
    db.add(job)
    db.flush()
    audit(db, actor=actor, action="training_job.create", record_type="training_job",
          record_id=job.id, detail={"layout": layout, "preset": preset_name})
    db.commit()
    return job


def get_job(db: Session, job_id: int, *, participant_id: int | None = None) -> TrainingJob:
    """Training job ``job_id`` (with ``participant_id``: only if it is that participant's)."""
    return get_or_404(db, TrainingJob, job_id, participant_id=participant_id)


def latest_metrics(db: Session, job: TrainingJob) -> dict | None:
    row = db.scalar(select(EpochMetric).where(EpochMetric.job_id == job.id)
                    .order_by(EpochMetric.epoch.desc()).limit(1))
    return row.values if row else None


def job_metrics(db: Session, job: TrainingJob) -> list[dict]:
    return [m.values for m in db.scalars(select(EpochMetric).where(EpochMetric.job_id == job.id)
                                         .order_by(EpochMetric.epoch))]


def policy_of_job(db: Session, job: TrainingJob) -> Policy | None:
    return db.scalar(select(Policy).where(Policy.job_id == job.id))


def cancel_job(db: Session, *, job: TrainingJob, actor: str) -> TrainingJob:
    """Queued jobs are cancelled at once; running ones stop after their current epoch."""
    if job.status in FINAL_STATUSES:
        raise Conflict(f"training job {job.id} is already {job.status}")
    job.cancel_requested = True
    if job.status == JobStatus.QUEUED:
        job.status, job.finished_at = JobStatus.CANCELLED, utcnow()
    audit(db, actor=actor, action="training_job.cancel", record_type="training_job",
          record_id=job.id)
    db.commit()
    return job


def get_policy(db: Session, policy_id: int, *, participant_id: int | None = None) -> Policy:
    """Policy ``policy_id`` (with ``participant_id``: only if it is that participant's)."""
    return get_or_404(db, Policy, policy_id, participant_id=participant_id)


def policy_files(settings: Settings, policy: Policy) -> dict[str, Path]:
    """The policy's files that exist, by name (see ``POLICY_FILES``), in this machine's data dir.

    They are written there from the database first where missing or changed, so the API serves
    a policy trained by a worker on any machine. (A policy stored before revision 0009 has its
    files only in the data dir.)
    """
    db = object_session(policy)
    if db is not None and policy.job_id is not None:
        write_back(db, policy.job_id, settings.data_dir / policy.directory, STORED_POLICY_FILES)
    out = {}
    for name, filename in POLICY_FILES.items():
        path = settings.data_dir / policy.directory / filename
        if path.exists():
            out[name] = path
    return out


# -- worker side ----------------------------------------------------------------------------
def _pid_alive(worker: str | None) -> bool:
    if not worker:
        return False
    host, _, pid = worker.rpartition(":")
    if host != socket.gethostname():
        return True  # another machine's worker: judged by its heartbeat only
    try:  # a killed child its parent has not reaped yet is a zombie: dead for our purposes
        return psutil.Process(int(pid)).status() != psutil.STATUS_ZOMBIE
    except (psutil.NoSuchProcess, ValueError):  # a zombie may also raise ZombieProcess
        return False
    except psutil.AccessDenied:
        return True


def claim(db: Session, job_id: int, me: str) -> bool:
    """Atomically take a queued job, or a running one whose worker is gone."""
    job = db.get(TrainingJob, job_id)
    if job is None or job.status not in _UNFINISHED or job.cancel_requested:
        return False
    if job.status == JobStatus.RUNNING:
        stale = job.heartbeat_at is None or utcnow() - job.heartbeat_at > STALE_AFTER
        if _pid_alive(job.worker) and not stale:
            return False
    res = db.execute(update(TrainingJob).where(
        TrainingJob.id == job_id, TrainingJob.status == job.status,
        TrainingJob.worker.is_(job.worker) if job.worker is None
        else TrainingJob.worker == job.worker).values(
        status=JobStatus.RUNNING, worker=me, heartbeat_at=utcnow(),
        started_at=job.started_at or utcnow()))
    db.commit()
    return res.rowcount == 1


def orphaned_jobs(db: Session) -> list[int]:
    """Jobs that no living worker is running: queued ones, and running ones whose worker died.

    An orphan whose cancel was requested is not re-run: it is marked cancelled here (its worker
    died before it could honour the request).
    """
    out = []
    for job in db.scalars(select(TrainingJob).where(
            TrainingJob.status.in_(_UNFINISHED))):
        if job.status == JobStatus.QUEUED:
            out.append(job.id)
            continue
        dead = not _pid_alive(job.worker) or job.heartbeat_at is None or (
            utcnow() - job.heartbeat_at > STALE_AFTER)
        if dead and job.cancel_requested:
            job.status, job.finished_at = JobStatus.CANCELLED, utcnow()
        elif dead:
            out.append(job.id)
    db.commit()
    return out


def requeue_dead_jobs(db: Session) -> list[int]:
    """Running jobs whose worker is dead, put back to ``queued`` for another worker to claim;
    returns their ids (to enqueue). Each job is moved by one caller only (a conditional
    update), so several workers watching at once enqueue it once. A dead job whose cancel was
    requested ends ``cancelled`` instead. Progress (``epoch``) and the stored checkpoint stay."""
    out = []
    for job in db.scalars(select(TrainingJob).where(TrainingJob.status == JobStatus.RUNNING)):
        stale = job.heartbeat_at is None or utcnow() - job.heartbeat_at > STALE_AFTER
        if not (stale or not _pid_alive(job.worker)):
            continue
        new = JobStatus.CANCELLED if job.cancel_requested else JobStatus.QUEUED
        res = db.execute(update(TrainingJob).where(
            TrainingJob.id == job.id, TrainingJob.status == JobStatus.RUNNING,
            TrainingJob.worker == job.worker).values(
            status=new, finished_at=utcnow() if new == JobStatus.CANCELLED else None))
        if res.rowcount == 1 and new == JobStatus.QUEUED:
            out.append(job.id)
    db.commit()
    return out


def run_job(job_id: int, settings: Settings) -> str:
    """Train job ``job_id`` (and the waiting jobs that can join it) to completion or cancel;
    returns its final status. The queue task's body (:mod:`server.services.jobrun`)."""
    from server.services.jobrun import run_group

    return run_group(job_id, settings)
