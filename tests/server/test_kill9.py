"""kill -9, for real: of a training worker mid-run, and of the API server mid-submission.

(a) A ``navstudy worker`` process killed with SIGKILL leaves its job ``running``; a new worker
re-enqueues the orphaned job at start-up and resumes it from its last checkpoint: no epoch is
reported twice, the epochs continue from the checkpoint instead of starting over, and the job
ends ``succeeded`` with a policy. A job cancelled while its worker is dead ends ``cancelled``
when the next worker starts, without being trained further. An embedded worker of
``navstudy serve`` that is killed is reaped and replaced by serve, and its job resumes.

(b) The API server killed with SIGKILL while demonstrations are being submitted never leaves a
half-stored demonstration, and every demonstration it answered 201 for is in the database.
"""

from __future__ import annotations

import csv
import io
import os
import signal
import socket
import sqlite3
import threading
import time
from dataclasses import dataclass, fields
from pathlib import Path

import httpx
import numpy as np
import torch
from _procs import (
    TERMINAL,
    TINY,
    bearer,
    room_strokes,
    running,
    start_server,
    start_worker,
    wait_for,
)
from sqlalchemy import select

from demos.stroke import Stroke
from server.db import session_scope
from server.migrate import upgrade
from server.models import (
    AuditEvent,
    Demonstration,
    EpochMetric,
    Participant,
    Policy,
    TrainingJob,
)
from server.services.demos import DemoSummary, submit_demo, unpack_transitions
from server.services.participants import create_participant
from server.services.storage import file_data, stored_names
from server.services.studies import create_study
from server.services.training import cancel_job, create_job, get_job, job_dir, orphaned_jobs
from server.settings import Settings
from server.worker import enqueue_job
from trainer.rundir import RunFile


def make_settings(tmp_path: Path) -> Settings:
    settings = Settings(data_dir=tmp_path, database_url=None, redis_url=None)
    upgrade(settings.db_url)
    return settings


def make_participant(settings: Settings, name: str) -> tuple[int, str]:
    """A study with one participant; returns the participant's id and invite token."""
    with session_scope(settings.db_url) as db:
        study = create_study(db, name=name, actor="test")
        participant, token = create_participant(db, study_id=study.id, actor="test")
        return participant.id, token


# -- (a) a worker killed mid-training ---------------------------------------------------------
EPOCHS, STEPS = 8, 1000  # about 1 s per epoch on one core: time to kill between epochs 2 and 8
KILL_CONFIG = {**TINY, "epochs": EPOCHS, "steps_per_epoch": STEPS}


@dataclass(frozen=True)
class JobState:
    status: str
    epoch: int
    worker: str | None
    error: str | None


def job_state(settings: Settings, job_id: int) -> JobState:
    with session_scope(settings.db_url) as db:
        j = db.get(TrainingJob, job_id)
        return JobState(j.status, j.epoch, j.worker, j.error)


def metric_rows(settings: Settings, job_id: int) -> list[tuple[int, dict]]:
    with session_scope(settings.db_url) as db:
        return [(m.epoch, m.values) for m in db.scalars(
            select(EpochMetric).where(EpochMetric.job_id == job_id).order_by(EpochMetric.id))]


def has_stored_checkpoint(settings: Settings, job_id: int) -> bool:
    with session_scope(settings.db_url) as db:
        return RunFile.CHECKPOINT in stored_names(db, job_id)


def stored_checkpoint(settings: Settings, job_id: int) -> bytes | None:
    with session_scope(settings.db_url) as db:
        return file_data(db, job_id, RunFile.CHECKPOINT)


def load_checkpoint(source: Path | bytes) -> dict:
    """A checkpoint from a run's file, or from the bytes stored in the database."""
    f = io.BytesIO(source) if isinstance(source, bytes) else source
    return torch.load(f, map_location="cpu", weights_only=False)


def queued_job(tmp_path: Path, name: str, overrides: dict) -> tuple[Settings, int]:
    """A participant with the persona's demonstrations and an enqueued job (no worker yet)."""
    settings = make_settings(tmp_path)
    participant_id, _ = make_participant(settings, name)
    with session_scope(settings.db_url) as db:
        participant = db.get(Participant, participant_id)
        for stroke in room_strokes():
            submit_demo(db, participant=participant, stroke=stroke)
        job_id = create_job(db, participant=participant, layout="room", overrides=overrides,
                            actor="test").id
    enqueue_job(settings, job_id)
    return settings, job_id


def test_killed_worker_resumes_from_its_checkpoint(tmp_path: Path) -> None:
    settings, job_id = queued_job(tmp_path, "kill -9 worker", KILL_CONFIG)
    ckpt = job_dir(settings, job_id) / "checkpoint.pt"
    host = socket.gethostname()

    first = start_worker(tmp_path, "worker1")
    with running(first):
        wait_for(lambda: (job_state(settings, job_id).epoch >= 2
                          and has_stored_checkpoint(settings, job_id)), timeout=120,
                 what="the first worker to report epoch 2 with a stored checkpoint",
                 procs=[first], interval=0.2)
        first.kill9()
    before = job_state(settings, job_id)
    assert before.status == "running", before
    assert before.worker == f"{host}:{first.pid}", before
    with session_scope(settings.db_url) as db:
        assert job_id in orphaned_jobs(db), "a job whose worker was killed is not orphaned"
    # the checkpoint the next worker resumes from is the stored one: the run writes its file,
    # then stores it, so a kill between the two leaves the file one checkpoint ahead of the
    # database, and that checkpoint's epochs are replayed
    stored = stored_checkpoint(settings, job_id)
    assert stored is not None, "no checkpoint was stored before the kill"
    state = load_checkpoint(stored)
    ck_epoch, ck_steps, ck_history = state["epoch"], state["env_steps"], state["history"]
    assert 1 <= ck_epoch < EPOCHS, f"the kill came too late (checkpoint at epoch {ck_epoch})"
    assert len(ck_history) == ck_epoch
    pre = dict(metric_rows(settings, job_id))
    assert sorted(pre) == list(range(1, max(pre) + 1)) and max(pre) >= ck_epoch, sorted(pre)
    for e in range(1, ck_epoch + 1):  # the checkpoint holds what was reported
        np.testing.assert_equal(ck_history[e - 1], pre[e])

    second = start_worker(tmp_path, "worker2")
    seen: list[JobState] = []

    def finished() -> JobState | None:
        s = job_state(settings, job_id)
        seen.append(s)
        return s if s.status in TERMINAL else None

    with running(second):
        done = wait_for(finished, timeout=120, what="the second worker to finish the job",
                        procs=[second], interval=0.2)
    assert done.status == "succeeded", (done, second.describe())
    assert done.error is None
    assert done.epoch == EPOCHS
    assert done.worker == f"{host}:{second.pid}", done

    # no epoch twice, none missing; what was reported before the kill is kept as it was
    rows = metric_rows(settings, job_id)
    epochs = [e for e, _ in rows]
    assert sorted(epochs) == list(range(1, EPOCHS + 1)), epochs
    after = dict(rows)
    for e, values in pre.items():  # replayed epochs (after the checkpoint) differ in clock only
        if e > ck_epoch:
            values = {k: v for k, v in values.items() if k != "elapsed_s"}
        np.testing.assert_equal({k: after[e][k] for k in values}, values)
    # the resumed run continues the checkpoint's counters and clock ...
    per_epoch_updates = STEPS // 5
    ck_updates, ck_elapsed = ck_history[-1]["updates"], state["elapsed"]
    for e in range(ck_epoch + 1, EPOCHS + 1):
        m = after[e]
        assert m["epoch"] == e
        assert m["env_steps"] == ck_steps + (e - ck_epoch) * STEPS, (e, m, ck_steps)
        assert m["updates"] == ck_updates + (e - ck_epoch) * per_epoch_updates, (e, m)
    first_new = max(pre) + 1
    assert after[first_new]["elapsed_s"] > ck_elapsed
    # ... and does not start over: the job's epoch never went back below the checkpoint's, and
    # the epochs before the checkpoint keep their original timings (a run started afresh would
    # have re-timed them in metrics.csv and the final checkpoint)
    progress = [s.epoch for s in seen]
    assert min(progress) >= ck_epoch and progress == sorted(progress), progress
    with open(job_dir(settings, job_id) / "metrics.csv", newline="") as f:
        csv_rows = list(csv.DictReader(f))
    assert [int(r["epoch"]) for r in csv_rows] == list(range(1, EPOCHS + 1))
    for e in range(1, ck_epoch + 1):
        assert float(csv_rows[e - 1]["elapsed_s"]) == ck_history[e - 1]["elapsed_s"], e
    final = load_checkpoint(ckpt)
    assert final["epoch"] == EPOCHS
    np.testing.assert_equal(final["history"][:ck_epoch], ck_history)

    with session_scope(settings.db_url) as db:
        policies = list(db.scalars(select(Policy).where(Policy.job_id == job_id)))
    assert len(policies) == 1
    assert (settings.data_dir / policies[0].directory / "policy.onnx").is_file()



def test_cancel_of_a_job_whose_worker_was_killed_takes_effect(tmp_path: Path) -> None:
    """Cancelled while its worker is dead: the next worker ends it ``cancelled``, not re-run."""
    settings, job_id = queued_job(tmp_path, "kill -9 then cancel", {**TINY, "epochs": 100})
    first = start_worker(tmp_path, "worker1")
    with running(first):
        wait_for(lambda: job_state(settings, job_id).epoch >= 1, timeout=120, procs=[first],
                 what="the first worker to report an epoch", interval=0.2)
        first.kill9()
    with session_scope(settings.db_url) as db:  # what POST /training-jobs/{id}/cancel does
        job = cancel_job(db, job=get_job(db, job_id), actor="test")
        assert job.status == "running"  # a running job is to stop after its current epoch
    before = job_state(settings, job_id)
    epochs_before = [e for e, _ in metric_rows(settings, job_id)]
    second = start_worker(tmp_path, "worker2")
    with running(second):
        done = wait_for(lambda: (s := job_state(settings, job_id)).status != "running" and s,
                        timeout=60, procs=[second], interval=0.2,
                        what="the second worker to end the cancelled orphan")
        assert second.alive(), second.describe()
    assert done.status == "cancelled", done
    assert done.epoch == before.epoch, "the cancelled job was trained further"
    assert [e for e, _ in metric_rows(settings, job_id)] == epochs_before
    with session_scope(settings.db_url) as db:
        job = get_job(db, job_id)
        assert job.finished_at is not None
        assert not list(db.scalars(select(Policy).where(Policy.job_id == job_id)))


def proc_state(pid: int) -> str | None:
    """The kernel's state letter of a process (``Z``: a zombie), or None when it is gone."""
    try:
        return Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except (OSError, IndexError):
        return None


def test_killed_embedded_worker_of_serve_is_replaced_and_job_resumes(tmp_path: Path) -> None:
    """The default deployment: ``navstudy serve`` with its embedded worker, which is killed
    (say by the OOM killer). serve reaps it and starts a new worker, which takes the job over
    and resumes it from its checkpoint."""
    settings, job_id = queued_job(tmp_path, "kill -9 embedded worker", {**TINY, "epochs": 100})
    server = start_server(tmp_path, "serve-with-worker", workers=1)
    with running(server):
        state = wait_for(lambda: (s := job_state(settings, job_id)).epoch >= 1 and s,
                         timeout=120, procs=[server], interval=0.2,
                         what="the embedded worker to report an epoch")
        pid = int(state.worker.rpartition(":")[2])
        assert pid != server.pid
        os.kill(pid, signal.SIGKILL)
        taken = wait_for(
            lambda: (s := job_state(settings, job_id)).worker != state.worker and s,
            timeout=90, procs=[server], interval=0.2,
            what=f"a replacement worker to take the job over (killed worker {pid} is in state "
                 f"{proc_state(pid)!r})")
        new_pid = int(taken.worker.rpartition(":")[2])
        assert new_pid not in (pid, server.pid)
        assert proc_state(pid) is None  # serve reaped the killed worker: no zombie left
        assert taken.status == "running" and taken.epoch >= state.epoch  # resumed, not restarted


# -- (b) the server killed while demonstrations are submitted ---------------------------------
N_THREADS = 6
KILL_AFTER_S = (0.3, 0.8)  # one round per delay: kill, restart, check


@dataclass
class Outcome:
    stroke: int  # index into the strokes
    status: int | None  # HTTP status, or None when the request failed
    demo_id: int | None = None
    error: str | None = None


def submit_until_killed(url: str, pid: int, token: str, strokes: list[Stroke],
                        warm: int, kill_after: float, kill) -> list[Outcome]:
    """Threads submitting strokes back to back; ``kill`` runs ``kill_after`` s after ``warm``
    201s. Returns every request's outcome."""
    outcomes: list[Outcome] = []
    lock = threading.Lock()
    stop = threading.Event()
    bodies = [s.model_dump(mode="json") for s in strokes]

    def loop(k: int) -> None:
        with httpx.Client(base_url=url, timeout=60, headers=bearer(token)) as c:
            i = k
            while not stop.is_set():
                try:
                    r = c.post(f"/participants/{pid}/demonstrations", json=bodies[i % len(bodies)])
                except httpx.TransportError as err:
                    with lock:
                        outcomes.append(Outcome(i % len(bodies), None, error=type(err).__name__))
                    return
                demo_id = r.json()["id"] if r.status_code == 201 else None
                with lock:
                    outcomes.append(Outcome(i % len(bodies), r.status_code, demo_id))
                i += N_THREADS

    threads = [threading.Thread(target=loop, args=(k,), daemon=True) for k in range(N_THREADS)]
    for t in threads:
        t.start()
    try:
        def warmed() -> bool:
            with lock:
                return sum(o.status == 201 for o in outcomes) >= warm

        wait_for(warmed, timeout=60, what=f"{warm} accepted demonstrations", interval=0.05)
        time.sleep(kill_after)
        kill()
    finally:
        stop.set()
        for t in threads:
            t.join(timeout=60)
    assert not any(t.is_alive() for t in threads), "a client thread hung after the kill"
    return outcomes


def check_demos_complete(settings: Settings) -> dict[int, dict]:
    """Every demonstration row is whole; returns id -> stroke JSON."""
    summary_keys = {f.name for f in fields(DemoSummary)}
    out = {}
    with session_scope(settings.db_url) as db:
        demos = list(db.scalars(select(Demonstration).order_by(Demonstration.id)))
        audited = set(db.scalars(select(AuditEvent.record_id).where(
            AuditEvent.action == "demonstration.create")))
        for d in demos:
            t, execution = unpack_transitions(d.transitions)
            n = d.n_transitions
            assert n > 0, d.id
            for name in ("obs", "action", "reward", "next_obs", "terminated"):
                assert len(getattr(t, name)) == n, (d.id, name, len(getattr(t, name)), n)
            assert len(execution) == n, d.id
            assert np.isfinite(t.obs).all() and np.isfinite(t.action).all(), d.id
            assert set(d.summary) == summary_keys, (d.id, sorted(d.summary))
            assert d.summary["n_transitions"] == n, d.id
            Stroke.model_validate(d.stroke)
            assert d.id in audited, f"demonstration {d.id} has no audit event"
            out[d.id] = d.stroke
    orphan_events = audited - set(out)
    assert not orphan_events, f"audit events of demonstrations not stored: {orphan_events}"
    return out


def test_server_killed_mid_submission_leaves_no_half_stored_demo(tmp_path: Path) -> None:
    settings = make_settings(tmp_path)
    participant_id, token = make_participant(settings, "kill -9 server")
    strokes = list(room_strokes())
    accepted: dict[int, int] = {}  # demo id -> stroke index, for every 201
    attempts = in_flight = 0
    for round_no, delay in enumerate(KILL_AFTER_S):
        server = start_server(tmp_path, f"server{round_no}")
        with running(server):
            outcomes = submit_until_killed(server.url, participant_id, token, strokes,
                                           warm=2 * N_THREADS, kill_after=delay,
                                           kill=server.kill9)
        attempts += len(outcomes)
        bad = [o for o in outcomes if o.status is not None and o.status != 201]
        assert not bad, bad
        accepted.update({o.demo_id: o.stroke for o in outcomes if o.status == 201})
        # requests cut off by the kill (a refused connection was not yet in flight)
        in_flight += sum(o.error not in (None, "ConnectError") for o in outcomes)
        check_demos_complete(settings)
    assert in_flight >= 1, "no request was in flight when the server was killed"

    server = start_server(tmp_path, "server-after")
    with running(server):
        stored = check_demos_complete(settings)
        missing = sorted(set(accepted) - set(stored))
        assert not missing, f"answered 201 but not stored: {missing}"
        for demo_id, i in accepted.items():
            assert stored[demo_id] == strokes[i].model_dump(mode="json"), demo_id
        assert len(accepted) <= len(stored) <= attempts
        con = sqlite3.connect(settings.data_dir / "navstudy.db")
        try:
            assert con.execute("PRAGMA integrity_check").fetchone() == ("ok",)
        finally:
            con.close()

        # the restarted server serves the same demonstrations and accepts new ones
        with httpx.Client(base_url=server.url, timeout=30, headers=bearer(token)) as c:
            r = c.get(f"/participants/{participant_id}/demonstrations")
            assert r.status_code == 200, r.text
            assert [d["id"] for d in r.json()] == sorted(stored)
            r = c.post(f"/participants/{participant_id}/demonstrations",
                       json=strokes[0].model_dump(mode="json"))
            assert r.status_code == 201, r.text
            assert r.json()["id"] > max(stored)

