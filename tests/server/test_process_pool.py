"""Stroke processing in a process pool beside the API (issue 19 item 14).

Speed is measured by `navstudy bench api`; these tests check where the work runs, that the
pool's results are the request thread's, and that the pool dies with the server.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
from pathlib import Path

import httpx
import psutil
import pytest

from demos.processing import DemoRejected, process_stroke
from server.bench_api import _free_port, _wait_up
from server.db import session_scope
from server.migrate import upgrade
from server.services import demos
from server.services.participants import create_participant
from server.services.studies import create_study
from server.settings import Settings

API = "/api/v1"
sqlite_only = pytest.mark.parametrize("server", ["sqlite"], indirect=True)


def test_pool_size_is_cores_minus_one_at_least_one() -> None:
    cores = len(os.sched_getaffinity(0))
    assert demos.pool_size(None) == max(1, cores - 1)
    assert demos.pool_size(0) == 0 and demos.pool_size(3) == 3


@sqlite_only
def test_strokes_are_processed_in_another_process_with_the_same_result(server) -> None:
    p = server.participant(server.study("pool")["id"])
    stroke = server.strokes[0]
    r = server.client.post(f"{API}/participants/{p.id}/demonstrations",
                           json=stroke.model_dump(), headers=p.headers)
    assert r.status_code == 201, r.text
    pids = demos.pool_pids()
    assert pids and os.getpid() not in pids
    assert all(psutil.Process(pid).ppid() == os.getpid() for pid in pids)
    # the Server-Timing header carries the pool wait plus the processing
    dur = float(r.headers["server-timing"].split("dur=")[-1])
    assert dur > 0
    here = process_stroke(stroke)
    assert r.json()["summary"] == here.summary.to_dict()
    assert r.json()["n_transitions"] == here.transitions.size


@sqlite_only
def test_a_rejected_stroke_is_422_with_its_reason_from_the_pool(server) -> None:
    p = server.participant(server.study("pool rejected")["id"])
    bad = server.strokes[0].model_copy(update={"points": server.strokes[0].points[:2]})
    with pytest.raises(DemoRejected) as here:
        process_stroke(bad)
    r = server.client.post(f"{API}/participants/{p.id}/demonstrations",
                           json=bad.model_dump(), headers=p.headers)
    assert r.status_code == 422
    assert r.json()["detail"] == here.value.reason
    assert server.count(demos.Demonstration, participant_id=p.id) == 0


def test_the_pool_dies_with_a_killed_server(tmp_path: Path, strokes) -> None:
    settings = Settings(data_dir=tmp_path / "data")
    upgrade(settings.db_url)
    with session_scope(settings.db_url) as db:
        study = create_study(db, name="pool kill", actor="test")
        participant, token = create_participant(db, study_id=study.id, actor="test")
    port = _free_port()
    env = {**os.environ, "NAVSTUDY_DATA_DIR": str(settings.data_dir)}
    env.pop("NAVSTUDY_STROKE_PROCESSES", None)
    proc = subprocess.Popen([sys.executable, "-m", "uvicorn", "--factory",
                             "server.app:create_app", "--host", "127.0.0.1", "--port",
                             str(port), "--log-level", "warning"], env=env)
    try:
        url = f"http://127.0.0.1:{port}"
        _wait_up(url, proc)
        r = httpx.post(f"{url}{API}/participants/{participant.id}/demonstrations",
                       content=strokes[0].model_dump_json(), timeout=120,
                       headers={"Authorization": f"Bearer {token}",
                                "Content-Type": "application/json"})
        assert r.status_code == 201, r.text
        children = psutil.Process(proc.pid).children(recursive=True)
        workers = [c for c in children if "spawn_main" in " ".join(c.cmdline())]
        assert len(workers) >= demos.pool_size(None)
        proc.send_signal(signal.SIGKILL)
        proc.wait(timeout=30)
        gone, alive = psutil.wait_procs(children, timeout=30)
        assert alive == [], f"pool processes outlived the killed server: {alive}"
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
