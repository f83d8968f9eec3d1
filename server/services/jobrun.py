"""Running training jobs on a worker: one job, or a group of waiting jobs trained together.

The queue task says "run job N". :func:`run_group` claims N, and when N starts afresh on the
stacked learner it also claims the waiting jobs that can share its updates, up to
``GROUP_SIZE``: the same layout and the same configuration apart from the seed (so one schedule
and one observation size). The group trains as one :class:`trainer.loop.Trainer` of E runs,
and each job keeps its own progress, metric rows, cancel, checkpoint and policy record. A run
trained with others follows the sample path it would follow alone
(docs/decisions/one-loop-for-e-runs.md), so grouping changes no job's result.

A member that is cancelled or withdrawn stops the group after that epoch: every other member
has just written its checkpoint, the member leaves (cancelled, or its files deleted), and the
rest go on at once from their checkpoints as a smaller group.

Every write first checks that the job still exists for the participant whose demos are being
trained on (a withdrawal deletes the job) and that it is still this worker's (a worker counted
dead has lost it to another).
"""

from __future__ import annotations

import logging
import shutil
import threading
from pathlib import Path

from sqlalchemy import select, update
from sqlalchemy.orm import Session

from server.db import session_scope
from server.models import EpochMetric, JobStatus, Participant, Policy, TrainingJob, utcnow
from server.services.audit import audit
from server.services.demos import demo_set, demo_set_hash
from server.services.storage import store_file, store_files, stored_names, write_back
from server.services.training import (
    HEARTBEAT_EVERY,
    STORED_POLICY_FILES,
    claim,
    code_version,
    job_dir,
    worker_id,
)
from server.settings import Settings
from sim.layout import layout_hash
from trainer.rundir import RunFile

log = logging.getLogger("navstudy.worker")

# (decision) At most 8 jobs train together: the stacked learner's updates/s per agent keep
# rising to about 8 runs on a 2-core machine (`navstudy bench train`), while a bigger group
# makes each participant wait for the slowest start.
GROUP_SIZE = 8
_GROUP_FREE = ("seed", "threads")  # config fields members may differ in


class Member:
    """One job of a group: its rows' owner, demos, config, directory and callbacks."""

    def __init__(self, settings: Settings, db: Session, job: TrainingJob, me: str) -> None:
        from trainer.config import TrainConfig

        self.url, self.me, self.settings = settings.db_url, me, settings
        self.job_id, self.owner, self.layout = job.id, job.participant_id, job.layout
        participant = db.get(Participant, self.owner)
        self.demos = demo_set(db, participant=participant, layout=job.layout)
        self.config = TrainConfig.from_dict(job.config)
        self.out_dir = job_dir(settings, job.id)
        self.outcome: str | None = None  # set when the member leaves or finishes
        # the database's checkpoint is the job's truth; a local one it does not know is stale
        if not write_back(db, job.id, self.out_dir, [RunFile.CHECKPOINT]):
            (self.out_dir / RunFile.CHECKPOINT).unlink(missing_ok=True)

    def ours(self, db: Session) -> TrainingJob | None:
        """The job row while it is this participant's and this worker's, else None (and
        ``outcome`` says why)."""
        j = db.get(TrainingJob, self.job_id)
        if j is None or j.participant_id != self.owner or db.get(Participant, self.owner) is None:
            self.outcome = "withdrawn"
            return None
        if j.worker != self.me:  # counted dead and taken over: the other worker writes now
            self.outcome = "taken over"
            return None
        return j

    def on_epoch(self, m) -> bool:
        with session_scope(self.url) as db:
            j = self.ours(db)
            if j is None:
                return False
            # an epoch replayed after a resume (the kill came after its report but before its
            # checkpoint) replaces the killed run's row; progress never goes back
            row = db.scalar(select(EpochMetric).where(
                EpochMetric.job_id == self.job_id, EpochMetric.epoch == m.epoch))
            if row is None:
                db.add(EpochMetric(job_id=self.job_id, epoch=m.epoch, values=m.to_dict()))
            else:
                row.values = m.to_dict()
            j.epoch, j.heartbeat_at = max(j.epoch, m.epoch), utcnow()
            if j.cancel_requested:
                self.outcome = JobStatus.CANCELLED
            return not j.cancel_requested

    def on_checkpoint(self, path: Path) -> None:
        with session_scope(self.url) as db:
            if self.ours(db) is not None:
                store_file(db, participant_id=self.owner, job_id=self.job_id,
                           name=RunFile.CHECKPOINT, data=path.read_bytes())

    def spec(self):
        from trainer.loop import RunSpec

        return RunSpec(f"job {self.job_id}", self.demos, self.config.seed, self.out_dir,
                       self.on_epoch, self.on_checkpoint)

    def leave(self) -> None:
        """End the job as ``outcome`` says (cancelled; withdrawn: its files go)."""
        if self.outcome == "withdrawn":
            shutil.rmtree(self.out_dir, ignore_errors=True)
            return
        if self.outcome == JobStatus.CANCELLED:
            with session_scope(self.url) as db:
                j = self.ours(db)
                if j is not None:
                    j.status, j.finished_at = JobStatus.CANCELLED, utcnow()

    def finish(self, trainer, index: int) -> None:
        """Export run ``index``'s policy, store its files and its policy row."""
        from trainer.artifacts import finalize
        from trainer.export import load_torchscript_policy
        from trainer.fidelity import evaluate_policy

        paths = finalize(trainer, self.out_dir, run=index)
        ev = evaluate_policy(load_torchscript_policy(paths["torchscript"]), self.demos,
                             seed=self.config.seed)
        with session_scope(self.url) as db:
            job = self.ours(db)
            if job is None:
                if self.outcome == "withdrawn":
                    shutil.rmtree(self.out_dir, ignore_errors=True)
                return
            store_files(db, participant_id=self.owner, job_id=self.job_id,
                        directory=self.out_dir, names=STORED_POLICY_FILES)
            fidelity = {k: v for k, v in ev.summary.items() if not isinstance(v, dict)}
            policy = Policy(participant_id=self.owner, job_id=job.id, layout=job.layout,
                            directory=str(self.out_dir.relative_to(self.settings.data_dir)),
                            # the run's own config: precision resolved (never "auto"), its seed
                            config=trainer.runs[index].config.to_dict(),
                            demo_set_hash=demo_set_hash(self.demos),
                            layout_hash=layout_hash(job.layout),
                            seed=self.config.seed, code_version=code_version(),
                            fidelity=fidelity)
            db.add(policy)
            job.status, job.finished_at = JobStatus.SUCCEEDED, utcnow()
            db.flush()
            audit(db, actor="system", action="policy.create", record_type="policy",
                  record_id=policy.id, detail={"job_id": job.id})
        self.outcome = JobStatus.SUCCEEDED

    def fail(self, err: Exception) -> None:
        with session_scope(self.url) as db:
            j = self.ours(db)
            if j is None:
                if self.outcome == "withdrawn":  # its files may have gone under the trainer
                    shutil.rmtree(self.out_dir, ignore_errors=True)
                return
            j.status, j.finished_at = JobStatus.FAILED, utcnow()
            j.error = f"{type(err).__name__}: {err}"
        self.outcome = JobStatus.FAILED


def _group_key(config: dict) -> dict:
    return {k: v for k, v in config.items() if k not in _GROUP_FREE}


def _companions(db: Session, lead: TrainingJob, settings: Settings, me: str,
                group_size: int) -> list[Member]:
    """Claim waiting fresh jobs that can train with ``lead`` (see the module docstring)."""
    if lead.config.get("learner", "fast") != "fast" or lead.epoch != 0 or stored_names(
            db, lead.id).get(RunFile.CHECKPOINT):
        return []
    key, out = _group_key(lead.config), []
    for job in db.scalars(select(TrainingJob).where(
            TrainingJob.status == JobStatus.QUEUED, TrainingJob.layout == lead.layout,
            TrainingJob.id != lead.id, TrainingJob.epoch == 0,
            TrainingJob.cancel_requested.is_(False)).order_by(TrainingJob.id)):
        if len(out) + 1 >= group_size:
            break
        if _group_key(job.config) != key or stored_names(db, job.id).get(RunFile.CHECKPOINT):
            continue
        if claim(db, job.id, me):
            try:
                out.append(Member(settings, db, db.get(TrainingJob, job.id), me))
            except Exception:  # it cannot start (say its demos went): it runs alone later
                db.execute(update(TrainingJob).where(TrainingJob.id == job.id).values(
                    status=JobStatus.QUEUED))
                db.commit()
    return out


def _heartbeat(url: str, ids: list[int], me: str, stop: threading.Event) -> None:
    """Write the jobs' heartbeat every ``HEARTBEAT_EVERY`` while they are ours, until ``stop``."""
    while not stop.wait(HEARTBEAT_EVERY.total_seconds()):
        try:
            with session_scope(url) as db:
                db.execute(update(TrainingJob).where(
                    TrainingJob.id.in_(ids), TrainingJob.worker == me,
                    TrainingJob.status == JobStatus.RUNNING).values(heartbeat_at=utcnow()))
        except Exception:  # a missed beat is not fatal: the next one (or the epoch) comes
            log.warning("heartbeat of training jobs %s failed", ids, exc_info=True)


def run_group(job_id: int, settings: Settings, group_size: int = GROUP_SIZE) -> str:
    """Train job ``job_id`` with the jobs that can join it; returns ``job_id``'s outcome
    ("skipped" when another worker has it). Safe to call twice: a job is claimed once."""
    from trainer.loop import Trainer

    me = worker_id()
    with session_scope(settings.db_url) as db:
        if not claim(db, job_id, me):
            return "skipped"
        lead = Member(settings, db, db.get(TrainingJob, job_id), me)
        members = [lead, *_companions(db, db.get(TrainingJob, job_id), settings, me,
                                      group_size)]
    if len(members) > 1:
        log.info("training jobs %s together", [m.job_id for m in members])
    stop = threading.Event()
    threading.Thread(target=_heartbeat, args=(settings.db_url, [m.job_id for m in members],
                                              me, stop), daemon=True).start()
    active = members
    try:
        while active:
            trainer = Trainer(active[0].config, [m.spec() for m in active])
            try:
                result = trainer.train(resume=True)
            except Exception as err:
                for m in active:
                    m.fail(err)
                if lead.outcome == JobStatus.FAILED:
                    raise
                return lead.outcome or JobStatus.FAILED
            if result.status == "finished":
                for i, m in enumerate(active):
                    m.finish(trainer, i)
                break
            # some member stopped the group: it leaves, the others resume from their checkpoints
            for m in active:
                if m.outcome is not None:
                    m.leave()
            active = [m for m in active if m.outcome is None]
    finally:
        stop.set()
    return lead.outcome or "skipped"
