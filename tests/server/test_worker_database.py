"""Issue 19, item 7 for ``navstudy worker``: a missing or replaced database is refused at start
unless ``--create-db``; a database file deleted or replaced while the worker runs stops it with
a loud message and its own exit status (real worker processes)."""

from __future__ import annotations

import os
import shutil
import sqlite3
import subprocess
from pathlib import Path

import pytest

from server.worker import DATABASE_GONE
from tests.server._procs import Proc, run_cli, wait_for


def test_worker_refuses_a_missing_database(tmp_path: Path) -> None:
    data = tmp_path / "var"
    r = run_cli(data, "worker", timeout=60)
    assert r.returncode == 1, r.stdout + r.stderr
    assert "navstudy worker: no database at" in r.stderr and "--create-db" in r.stderr
    assert not (data / "navstudy.db").exists()  # nothing was created


def test_worker_refuses_a_replaced_database(tmp_path: Path) -> None:
    data = tmp_path / "var"
    data.mkdir()
    sqlite3.connect(data / "navstudy.db").close()  # an empty file where the database was
    r = run_cli(data, "worker", timeout=60)
    assert r.returncode == 1, r.stdout + r.stderr
    assert "is not a navstudy database" in r.stderr
    with sqlite3.connect(data / "navstudy.db") as db:  # and it was left as it was
        assert db.execute("select count(*) from sqlite_master").fetchone() == (0,)


def _running_worker(tmp_path: Path, *args: str) -> tuple[Proc, Path]:
    """A worker on ``tmp_path/var``, its log outside the data dir (which the test deletes)."""
    data = tmp_path / "var"
    worker = Proc("worker", ["worker", *args], tmp_path / "logs",
                  env={"NAVSTUDY_DATA_DIR": str(data)})
    wait_for(lambda: "navstudy worker: queue" in worker.log_tail(), timeout=120,
             what="the worker to start", procs=[worker])
    return worker, data


def _exit_status(worker: Proc, timeout: float = 60) -> int:
    try:
        return worker.popen.wait(timeout=timeout)
    except subprocess.TimeoutExpired:
        worker.stop()
        raise AssertionError(f"the worker went on running\n{worker.describe()}") from None


@pytest.mark.parametrize("how", ["deleted", "replaced"])
def test_worker_stops_loudly_when_its_database_goes(tmp_path: Path, how: str) -> None:
    # --create-db: a new data dir is accepted when told to (the worker creates and migrates it)
    worker, data = _running_worker(tmp_path, "--create-db")
    db = data / "navstudy.db"
    assert db.exists()
    if how == "deleted":
        # moved out of the way in one step, then deleted: an rmtree of the live directory races
        # the worker's queue, which re-creates its SQLite -wal/-shm files there while it polls
        gone = tmp_path / "deleted"
        os.rename(data, gone)
    else:  # a copy moved over it: same content, another file (a restore done by rename)
        shutil.copy(db, data / "copy.db")
        os.replace(data / "copy.db", db)
    assert _exit_status(worker) == DATABASE_GONE, worker.describe()
    if how == "deleted":
        shutil.rmtree(gone)
    log = worker.log_tail(6000)
    assert f"the database file {db} was {how} while the server was running" in log, log
    assert "navstudy worker: stopped:" in log
    if how == "deleted":
        assert not db.exists()  # it did not create a new, empty one
