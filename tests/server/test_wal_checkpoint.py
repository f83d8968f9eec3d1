"""The API process checkpoints SQLite's write-ahead log from a thread, not in the commits of its
requests (server.db.WalCheckpointer; issue 19 item 14)."""

from __future__ import annotations

import os
import sqlite3
import threading
from pathlib import Path

from fastapi.testclient import TestClient
from sqlalchemy import text

from server.app import create_app
from server.db import WAL_AUTOCHECKPOINT_PAGES, WalCheckpointer, get_engine, session_scope
from server.migrate import upgrade
from server.settings import Settings

BLOB = os.urandom(3 * 1024 * 1024)  # 3 MB: most of SQLite's 1000-page (4 MB) threshold


def settings_for(tmp_path: Path) -> Settings:
    settings = Settings(data_dir=tmp_path, database_url=None, redis_url=None)
    upgrade(settings.db_url)
    with session_scope(settings.db_url) as db:
        db.execute(text("CREATE TABLE ballast (id INTEGER PRIMARY KEY, data BLOB)"))
    return settings


def autocheckpoint(url: str) -> int:
    with get_engine(url).connect() as conn:
        return conn.exec_driver_sql("PRAGMA wal_autocheckpoint").scalar_one()


def write_ballast(url: str, commits: int) -> None:
    for _ in range(commits):  # one commit each, as a stroke's store makes
        with session_scope(url) as db:
            db.execute(text("INSERT INTO ballast (data) VALUES (:d)"), {"d": BLOB})


def wal_bytes(settings: Settings) -> int:
    return os.path.getsize(f"{settings.data_dir / 'navstudy.db'}-wal")


def test_commits_do_not_checkpoint_while_the_checkpointer_runs(tmp_path: Path) -> None:
    settings = settings_for(tmp_path)
    url = settings.db_url
    assert autocheckpoint(url) == WAL_AUTOCHECKPOINT_PAGES  # SQLite's default, without it

    # with SQLite's default, the commit past 1000 pages checkpoints and the WAL starts over:
    # three 3 MB commits never make it reach 9 MB
    write_ballast(url, 3)
    assert wal_bytes(settings) < 8 * 1024 * 1024

    checkpointer = WalCheckpointer(url, interval=3600.0).start()  # its thread stays asleep
    try:
        assert autocheckpoint(url) == 0
        start = WalCheckpointer(url).checkpoint()  # begin from an empty WAL
        assert start[0] == 0 and start[1] == start[2]
        write_ballast(url, 3)
        # no commit checkpointed: every frame of the three commits is still in the WAL
        busy, frames, done = checkpointer.checkpoint()
        assert frames * 4096 >= 3 * len(BLOB), frames
        # ... until the checkpointer's PASSIVE checkpoint, which copied all of them
        assert busy == 0 and done == frames
    finally:
        checkpointer.stop()
    assert autocheckpoint(url) == WAL_AUTOCHECKPOINT_PAGES  # handed back to the commits


def test_the_thread_checkpoints_when_the_wal_changed(tmp_path: Path) -> None:
    settings = settings_for(tmp_path)
    url = settings.db_url
    checkpointer = WalCheckpointer(url, interval=0.05)
    runs: list[tuple[int, int, int]] = []
    done = threading.Event()
    real = checkpointer.checkpoint

    def counted() -> tuple[int, int, int]:
        runs.append(result := real())
        done.set()
        return result

    checkpointer.checkpoint = counted  # type: ignore[method-assign]
    checkpointer.start()
    try:
        write_ballast(url, 2)
        assert done.wait(30), "the thread never checkpointed the changed WAL"
        assert runs[-1][0] == 0 and runs[-1][2] == runs[-1][1] > 0
        # an unchanged WAL is left alone
        done.clear()
        seen = len(runs)
        assert not done.wait(0.5)
        assert len(runs) == seen
    finally:
        checkpointer.stop()


def test_the_app_runs_a_checkpointer_for_its_lifetime(tmp_path: Path) -> None:
    settings = settings_for(tmp_path)

    def running() -> bool:
        return any(t.name == "navstudy-wal-checkpoint" for t in threading.enumerate())

    assert not running()
    with TestClient(create_app(settings)) as client:
        assert running()
        assert autocheckpoint(settings.db_url) == 0
        assert client.get("/healthz").status_code == 200
    assert not running()
    assert autocheckpoint(settings.db_url) == WAL_AUTOCHECKPOINT_PAGES
    # at shutdown the WAL was checkpointed: a new reader finds every row in the file
    conn = sqlite3.connect(settings.data_dir / "navstudy.db")
    try:
        busy, frames, copied = conn.execute("PRAGMA wal_checkpoint(PASSIVE)").fetchone()
        assert busy == 0 and copied == frames
    finally:
        conn.close()


def test_a_deleted_database_is_not_created_again(tmp_path: Path) -> None:
    """The thread runs beside a server whose file may be deleted (FileWatch's 503); it must not
    bring back an empty database at that path."""
    data = tmp_path / "data dir #1"  # a path that needs quoting in SQLite's URI
    data.mkdir()
    settings = settings_for(data)
    checkpointer = WalCheckpointer(settings.db_url, interval=0.05).start()
    try:
        write_ballast(settings.db_url, 1)
        assert checkpointer.checkpoint()[0] == 0  # it reads the quoted path
        get_engine(settings.db_url).dispose()
        for name in ("navstudy.db", "navstudy.db-wal", "navstudy.db-shm"):
            (data / name).unlink(missing_ok=True)
        try:
            checkpointer.checkpoint()
        except sqlite3.OperationalError as err:
            assert "unable to open" in str(err)
        else:
            raise AssertionError("a checkpoint of a deleted database succeeded")
    finally:
        checkpointer.stop()  # logs the failed last checkpoint; raises nothing
    assert not (data / "navstudy.db").exists()
