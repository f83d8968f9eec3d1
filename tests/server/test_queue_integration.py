"""The training queue end to end, with real processes: API server + huey worker + SQLite.

An experimenter is created with the CLI, then everything goes over HTTP: log in, create a study
and participants, submit a persona's strokes with the participant's invite token, submit a
training job, watch it run in a separate ``navstudy worker`` process, and download the policy it
produced and run it with onnxruntime. A running job can also be cancelled.
"""

from __future__ import annotations

import io
import socket
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

import httpx
import numpy as np
import onnxruntime as ort
import pytest
import torch
from _procs import (
    ROOM_OBS,
    TERMINAL,
    TINY,
    Proc,
    Server,
    bearer,
    room_strokes,
    run_cli,
    start_server,
    start_worker,
    wait_for,
)

from server.services.training import job_dir
from server.settings import Settings
from sim.layout import get_layout

PASSWORD = "correct horse battery"
METRIC_KEYS = {"epoch", "epochs", "env_steps", "updates", "eval_return", "success_rate",
               "collision_rate", "timeout_rate", "bc_loss", "critic_loss", "actor_loss",
               "elapsed_s"}


@dataclass
class Stack:
    data_dir: Path
    server: Server
    worker: Proc
    http: httpx.Client
    exp: dict[str, str]  # the experimenter's Authorization header

    def wait_job(self, job_id: int, until, what: str, timeout: float = 120,
                 seen: list | None = None) -> dict:
        def poll():
            r = self.http.get(f"/training-jobs/{job_id}", headers=self.exp)
            assert r.status_code == 200, r.text
            job = r.json()
            if seen is not None:
                seen.append(job)
            return job if until(job) else None

        return wait_for(poll, timeout=timeout, what=what, interval=0.2,
                        procs=[self.server, self.worker])

    def new_participant(self, study_id: int) -> dict:
        r = self.http.post(f"/studies/{study_id}/participants", json={}, headers=self.exp)
        assert r.status_code == 201, r.text
        return r.json()

    def submit_strokes(self, participant: dict, strokes) -> list[dict]:
        out = []
        for s in strokes:
            r = self.http.post(f"/participants/{participant['id']}/demonstrations",
                               json=s.model_dump(mode="json"),
                               headers=bearer(participant["invite_token"]))
            assert r.status_code == 201, r.text
            out.append(r.json())
        return out


@pytest.fixture(scope="module")
def stack(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Stack]:
    data_dir = tmp_path_factory.mktemp("queue")
    made = run_cli(data_dir, "experimenter", "create", "alice", "--password", PASSWORD)
    assert made.returncode == 0, made.stdout + made.stderr
    assert "experimenter 'alice' created" in made.stdout
    server = start_server(data_dir)
    worker = start_worker(data_dir)
    try:
        with httpx.Client(base_url=server.url, timeout=30) as http:
            r = http.post("/auth/login", json={"username": "alice", "password": PASSWORD})
            assert r.status_code == 200, r.text
            yield Stack(data_dir, server, worker, http, bearer(r.json()["token"]))
    finally:
        worker.stop()
        server.stop()


@pytest.fixture(scope="module")
def strokes():
    return room_strokes()  # persona_strokes("front-curve", "room")


@pytest.mark.filterwarnings("ignore:`torch.jit.load` is deprecated:DeprecationWarning")
def test_demonstrations_to_downloaded_policy(stack: Stack, strokes) -> None:
    http, exp = stack.http, stack.exp
    r = http.post("/studies", json={"name": "queue integration"}, headers=exp)
    assert r.status_code == 201, r.text
    study_id = r.json()["id"]
    alice_p = stack.new_participant(study_id)
    other = stack.new_participant(study_id)
    own, foreign = bearer(alice_p["invite_token"]), bearer(other["invite_token"])

    demos = stack.submit_strokes(alice_p, strokes)
    assert len(demos) == len(strokes) >= 3
    assert all(d["layout"] == "room" and d["kept"] and d["n_transitions"] > 0 for d in demos)

    r = http.post(f"/participants/{alice_p['id']}/training-jobs",
                  json={"layout": "room", "overrides": TINY}, headers=exp)
    assert r.status_code == 202, r.text
    job = r.json()
    assert job["status"] in ("queued", "running")
    assert job["progress"] == {"epoch": 0, "total": 3}
    assert job["policy_id"] is None

    seen: list[dict] = []
    done = stack.wait_job(job["id"], lambda j: j["status"] in TERMINAL,
                          "the training job to finish", seen=seen)
    assert done["status"] == "succeeded", done
    assert done["error"] is None
    assert done["progress"] == {"epoch": 3, "total": 3}
    # trained by the separate worker process, not by the API server
    assert done["worker"] == f"{socket.gethostname()}:{stack.worker.pid}", done["worker"]
    assert done["started_at"] and done["finished_at"]
    assert isinstance(done["policy_id"], int)
    latest = done["latest_metrics"]
    assert latest is not None and METRIC_KEYS <= set(latest) and latest["epoch"] == 3
    epochs_seen = [j["progress"]["epoch"] for j in seen]
    assert epochs_seen == sorted(epochs_seen), f"progress went backwards: {epochs_seen}"
    assert {j["status"] for j in seen} <= {"queued", "running", "succeeded"}

    # the participant sees their own job; another participant does not
    assert http.get(f"/training-jobs/{job['id']}", headers=own).json()["status"] == "succeeded"
    assert http.get(f"/training-jobs/{job['id']}", headers=foreign).status_code == 404

    r = http.get(f"/training-jobs/{job['id']}/metrics", headers=exp)
    assert r.status_code == 200, r.text
    metrics = r.json()
    assert [m["epoch"] for m in metrics] == [1, 2, 3]
    # 200 pre-fill steps, then 100 interactions and 100 / 5 = 20 updates per epoch
    assert [m["env_steps"] for m in metrics] == [300, 400, 500]
    assert [m["updates"] for m in metrics] == [20, 40, 60]
    assert metrics[-1] == latest

    policy_id = done["policy_id"]
    r = http.get(f"/policies/{policy_id}", headers=exp)
    assert r.status_code == 200, r.text
    policy = r.json()
    assert policy["job_id"] == job["id"] and policy["participant_id"] == alice_p["id"]
    assert policy["layout"] == "room"
    assert policy["config"]["epochs"] == 3 and policy["config"]["hidden"] == [32, 32, 32]
    assert len(policy["demo_set_hash"]) == 64
    assert policy["layout_hash"] == get_layout("room").content_hash  # the layout it learned in
    assert policy["fidelity"], "the policy has no fidelity summary"
    assert {"onnx", "torchscript", "config", "metrics", "plot"} <= set(policy["files"])
    out_dir = job_dir(Settings(data_dir=stack.data_dir), job["id"])
    assert (out_dir / "policy.onnx").is_file() and (out_dir / "checkpoint.pt").is_file()

    r = http.get(f"/policies/{policy_id}/files/onnx", headers=exp)
    assert r.status_code == 200, r.text
    onnx_bytes = r.content
    r = http.get(f"/policies/{policy_id}/files/onnx", headers=own)
    assert r.status_code == 200 and r.content == onnx_bytes
    for path in (f"/policies/{policy_id}", f"/policies/{policy_id}/files/onnx"):
        r = http.get(path, headers=foreign)
        assert r.status_code == 404, (path, r.status_code)
        assert r.content != onnx_bytes

    sess = ort.InferenceSession(onnx_bytes, providers=["CPUExecutionProvider"])
    (inp,) = sess.get_inputs()
    assert inp.shape[-1] == ROOM_OBS
    rng = np.random.default_rng(0)
    obs = np.concatenate([rng.uniform(0.0, 3.0, (64, ROOM_OBS)),
                          rng.normal(0.0, 50.0, (64, ROOM_OBS)),  # far outside the training data
                          np.zeros((1, ROOM_OBS))]).astype(np.float32)
    (action,) = sess.run(None, {inp.name: obs})
    assert action.shape == (len(obs), 2)
    assert np.isfinite(action).all()
    v, omega = action[:, 0], action[:, 1]
    assert v.min() >= 0.10 - 1e-5 and v.max() <= 0.25 + 1e-5, (v.min(), v.max())
    assert omega.min() >= -1.0 - 1e-5 and omega.max() <= 1.0 + 1e-5, (omega.min(), omega.max())

    # the TorchScript file is the same policy
    r = http.get(f"/policies/{policy_id}/files/torchscript", headers=own)
    assert r.status_code == 200
    ts = torch.jit.load(io.BytesIO(r.content), map_location="cpu").eval()
    with torch.no_grad():
        ts_action = ts(torch.from_numpy(obs)).numpy()
    np.testing.assert_allclose(ts_action, action, atol=1e-5)


def test_cancel_a_running_job(stack: Stack, strokes) -> None:
    http, exp = stack.http, stack.exp
    r = http.post("/studies", json={"name": "queue cancel"}, headers=exp)
    assert r.status_code == 201, r.text
    participant = stack.new_participant(r.json()["id"])
    stack.submit_strokes(participant, strokes[:5])

    r = http.post(f"/participants/{participant['id']}/training-jobs",
                  json={"layout": "room", "overrides": {**TINY, "epochs": 100}}, headers=exp)
    assert r.status_code == 202, r.text
    job_id = r.json()["id"]
    running = stack.wait_job(job_id, lambda j: j["progress"]["epoch"] >= 1 or
                             j["status"] in TERMINAL, "the first epoch to be reported")
    assert running["status"] == "running", running

    r = http.post(f"/training-jobs/{job_id}/cancel",
                  headers=bearer(participant["invite_token"]))
    assert r.status_code == 403, "a participant may not cancel a training job"
    r = http.post(f"/training-jobs/{job_id}/cancel", headers=exp)
    assert r.status_code == 200, r.text
    assert r.json()["status"] == "running"  # a running job stops after its current epoch

    done = stack.wait_job(job_id, lambda j: j["status"] in TERMINAL, "the job to stop",
                          timeout=60)
    assert done["status"] == "cancelled", done
    assert done["policy_id"] is None and done["finished_at"]
    assert 1 <= done["progress"]["epoch"] < 100
    metrics = http.get(f"/training-jobs/{job_id}/metrics", headers=exp).json()
    assert [m["epoch"] for m in metrics] == list(range(1, done["progress"]["epoch"] + 1))
    # a cancelled run leaves a checkpoint (so it could be resumed) and no exported policy
    out_dir = job_dir(Settings(data_dir=stack.data_dir), job_id)
    assert (out_dir / "checkpoint.pt").is_file()
    assert not (out_dir / "policy.onnx").exists()
    r = http.post(f"/training-jobs/{job_id}/cancel", headers=exp)
    assert r.status_code == 409, r.text
    # the worker is free again: it is still alive and the job stays cancelled
    assert stack.worker.alive(), stack.worker.describe()
