"""Workers on other machines, for real: PostgreSQL + redis-server + two ``navstudy worker``
processes, each with its own data dir (no shared filesystem), and the API in a third data dir.

A job starts on one worker, which is killed with SIGKILL; the other sees the dead worker, takes
the job and resumes it from the last checkpoint stored in the database. The finished policy
downloads through the API. The resumed run equals an uninterrupted run of the same seed value
by value (issue 19, item 10): every epoch's metrics but the wall-clock, the final networks
and buffer. Replayed epochs (reported, but after the last checkpoint) replace the killed run's
rows, and the job's progress never goes back.
"""

from __future__ import annotations

import io
from pathlib import Path

import numpy as np
import pytest
import torch
from _procs import TERMINAL, TINY, room_strokes, running, start_worker, wait_for
from _services import RedisServer
from fastapi.testclient import TestClient
from sqlalchemy import select

from server.app import create_app
from server.db import get_engine, session_scope
from server.models import EpochMetric, TrainingJob
from server.services.accounts import create_experimenter
from server.services.storage import file_data
from server.settings import Settings
from trainer.rundir import RunFile

API = "/api/v1"
# 8 epochs of 1000 interactions (about 1 s each on one core), a checkpoint every 3: a kill seen
# at epoch 4 or 5 falls after the epoch-3 checkpoint, so those epochs are replayed.
EPOCHS, EVERY = 8, 3
CONFIG = {**TINY, "epochs": EPOCHS, "steps_per_epoch": 1000, "checkpoint_every": EVERY,
          "seed": 11}


@pytest.fixture
def redis(tmp_path: Path):
    server = RedisServer.start(tmp_path / "redis")
    yield server
    server.stop()


def job_row(url: str, job_id: int) -> TrainingJob:
    with session_scope(url) as db:
        return db.get(TrainingJob, job_id)


def metrics(url: str, job_id: int) -> dict[int, dict]:
    with session_scope(url) as db:
        return {m.epoch: m.values for m in db.scalars(
            select(EpochMetric).where(EpochMetric.job_id == job_id))}


def stored_checkpoint(url: str, job_id: int) -> dict | None:
    with session_scope(url) as db:
        data = file_data(db, job_id, RunFile.CHECKPOINT)
    return None if data is None else torch.load(io.BytesIO(data), weights_only=False)


def assert_same(a: object, b: object, where: str) -> None:
    """Equal to the bit: tensors, arrays, and the containers that hold them."""
    if isinstance(a, dict):
        assert isinstance(b, dict) and a.keys() == b.keys(), where
        for k in a:
            assert_same(a[k], b[k], f"{where}.{k}")
    elif isinstance(a, list | tuple):
        assert len(a) == len(b), where
        for i, (x, y) in enumerate(zip(a, b, strict=True)):
            assert_same(x, y, f"{where}[{i}]")
    elif isinstance(a, torch.Tensor):
        assert torch.equal(a, b), where
    else:
        np.testing.assert_equal(a, b, err_msg=where)


def without_clock(rows: dict[int, dict]) -> dict[int, dict]:
    return {e: {k: v for k, v in m.items() if k != "elapsed_s"} for e, m in rows.items()}


def test_kill9_hands_the_job_to_the_other_worker(tmp_path: Path, pg_cluster, pg_template,
                                                 redis: RedisServer) -> None:
    url = pg_cluster.create_database(template=pg_template)
    env = {"NAVSTUDY_DATABASE_URL": url, "NAVSTUDY_REDIS_URL": redis.url}
    api = Settings(data_dir=tmp_path / "api", database_url=url, redis_url=redis.url)
    client = TestClient(create_app(api), raise_server_exceptions=False)
    with session_scope(url) as db:
        create_experimenter(db, username="alice", password="correct horse battery")
    token = client.post(f"{API}/auth/login", json={"username": "alice",
                                                   "password": "correct horse battery"})
    exp = {"Authorization": f"Bearer {token.json()['token']}"}
    study = client.post(f"{API}/studies", json={"name": "scale-out"}, headers=exp).json()

    def participant_with_job() -> int:
        p = client.post(f"{API}/studies/{study['id']}/participants", json={},
                        headers=exp).json()
        for stroke in room_strokes():
            r = client.post(f"{API}/participants/{p['id']}/demonstrations",
                            json=stroke.model_dump(),
                            headers={"Authorization": f"Bearer {p['invite_token']}"})
            assert r.status_code == 201, r.text
        r = client.post(f"{API}/participants/{p['id']}/training-jobs",
                        json={"layout": "room", "overrides": CONFIG}, headers=exp)
        assert r.status_code == 202, r.text
        return r.json()["id"]

    workers = [start_worker(tmp_path / f"worker{i}", f"worker{i}", env) for i in (1, 2)]
    with running(*workers):
        job_id = participant_with_job()  # enqueued on Redis by the API
        started = wait_for(lambda: (j := job_row(url, job_id)).epoch >= EVERY + 1 and j,
                           timeout=600, what="a worker to report the epoch after a checkpoint",
                           procs=workers, interval=0.1)
        victim = next(w for w in workers if started.worker.endswith(f":{w.pid}"))
        victim.kill9()
        survivor = next(w for w in workers if w is not victim)
        before = metrics(url, job_id)
        ck = stored_checkpoint(url, job_id)
        assert ck is not None and ck["epoch"] == EVERY, "no checkpoint in the database"
        replayed = [e for e in before if e > ck["epoch"]]
        assert replayed, f"the kill came too late to replay an epoch ({sorted(before)})"
        progress = []

        def finished() -> TrainingJob | None:
            j = job_row(url, job_id)
            progress.append(j.epoch)
            return j if j.status in TERMINAL else None

        done = wait_for(finished, timeout=600, what="the other worker to finish the job",
                        procs=[survivor], interval=0.1)
        assert done.status == "succeeded", (done.error, survivor.describe())
        assert done.worker.endswith(f":{survivor.pid}"), done.worker
        # progress never went back below what the killed worker had reported
        assert progress == sorted(progress) and progress[0] >= max(before), progress

        # the uninterrupted run of the same seed, by the same worker processes
        twin_id = participant_with_job()
        twin = wait_for(lambda: (j := job_row(url, twin_id)).status in TERMINAL and j,
                        timeout=600, what="the uninterrupted twin to finish", procs=[survivor])
        assert twin.status == "succeeded", twin.error

    # no epoch twice or missing, and the replayed epochs' rows are the resumed run's
    rows, twin_rows = metrics(url, job_id), metrics(url, twin_id)
    assert sorted(rows) == list(range(1, EPOCHS + 1))
    final = stored_checkpoint(url, job_id)
    assert final["epoch"] == EPOCHS
    for e, m in rows.items():
        np.testing.assert_equal(m, final["history"][e - 1])
    assert any(rows[e]["elapsed_s"] != before[e]["elapsed_s"] for e in replayed), \
        "the replayed epochs kept the killed run's rows"
    # value by value equal to the uninterrupted run (all but the wall-clock)
    np.testing.assert_equal(without_clock(rows), without_clock(twin_rows))
    twin_final = stored_checkpoint(url, twin_id)
    for part in ("learner", "buffer", "env", "obs", "env_steps", "rng"):
        assert_same(final[part], twin_final[part], part)

    # the policy downloads through the API, whose data dir no worker ever wrote to
    r = client.get(f"{API}/training-jobs/{job_id}", headers=exp)
    assert r.status_code == 200, r.text
    policy_id = r.json().get("policy_id")
    assert policy_id, r.json()
    r = client.get(f"{API}/policies/{policy_id}", headers=exp)
    assert set(r.json()["files"]) >= {"onnx", "torchscript", "config", "metrics"}, r.json()
    onnx = client.get(f"{API}/policies/{policy_id}/files/onnx", headers=exp)
    assert onnx.status_code == 200 and len(onnx.content) > 1000
    assert not list((tmp_path / victim.name).rglob("policy.onnx"))  # killed before the end
    with session_scope(url) as db:
        assert file_data(db, job_id, RunFile.ONNX) == onnx.content
    client.close()
    get_engine(url).dispose()
