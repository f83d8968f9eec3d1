"""Issue 19, items 7 and 8: a vanished database is refused and detected; health that means
something (/healthz liveness, /readyz readiness with a read-only database giving 503)."""

from __future__ import annotations

import shutil
import sqlite3

from fastapi.testclient import TestClient

from server.app import create_app
from server.db import session_scope
from server.serve import MissingDatabase, require_database
from server.services.accounts import create_experimenter
from server.settings import Settings
from tests.server._procs import run_cli
from tests.server.conftest import API


def test_serve_refuses_a_missing_database(tmp_path):
    data = tmp_path / "var"
    r = run_cli(data, "serve", "--port", "0", "--workers", "0", timeout=60)
    assert r.returncode == 1
    assert "no database at" in r.stderr and "--create-db" in r.stderr
    assert not (data / "navstudy.db").exists()  # nothing was created


def test_a_replaced_database_is_refused(tmp_path):
    db = tmp_path / "navstudy.db"
    sqlite3.connect(db).close()  # an empty file where the study database was
    url = f"sqlite:///{db}"
    try:
        require_database(url, create=False)
        raise AssertionError("an empty database was accepted")
    except MissingDatabase as err:
        assert "is not a navstudy database" in str(err)
    require_database(url, create=True)  # told to: accepted


def test_deleting_the_data_dir_while_running_fails_loudly(tmp_path):
    settings = Settings(data_dir=tmp_path / "var", database_url=None, redis_url=None)
    client = TestClient(create_app(settings), raise_server_exceptions=False)
    with session_scope(settings.db_url) as db:
        create_experimenter(db, username="alice", password="alice password")
    token = client.post(f"{API}/auth/login", json={"username": "alice",
                                                    "password": "alice password"}).json()
    headers = {"Authorization": f"Bearer {token['token']}"}
    assert client.post(f"{API}/studies", json={"name": "before"},
                       headers=headers).status_code == 201
    assert client.get("/healthz").json() == {"ok": True, "detail": "alive"}
    shutil.rmtree(settings.data_dir)
    r = client.post(f"{API}/studies", json={"name": "after"}, headers=headers)
    assert r.status_code == 503
    assert "was deleted while the server was running" in r.json()["detail"]
    r = client.get("/healthz")
    assert r.status_code == 503 and "was deleted" in r.json()["detail"]
    r = client.get("/readyz")
    assert r.status_code == 503 and r.json()["checks"]["database"]["ok"] is False
    assert not (settings.data_dir / "navstudy.db").exists()  # no new empty database
    client.close()


def test_readyz_reports_each_check(server):
    r = server.client.get("/readyz")
    assert r.status_code == 200, r.text
    body = r.json()
    assert body["ok"] is True and body["detail"] == "ready"
    checks = body["checks"]
    assert checks["database"] == {"ok": True, "detail": "writable"}
    assert checks["queue"]["ok"] is True and checks["queue"]["pending"] == 0
    assert checks["disk"]["ok"] is True and checks["disk"]["free_mb"] > 0
    assert checks["workers"]["required"] is False and checks["workers"]["running_jobs"] == []


def test_readyz_fails_on_a_full_disk_requirement(tmp_path):
    settings = Settings(data_dir=tmp_path, database_url=None, redis_url=None,
                        min_free_disk_mb=10**12)
    with TestClient(create_app(settings)) as client:
        r = client.get("/readyz")
    assert r.status_code == 503
    assert r.json()["checks"]["disk"]["detail"].startswith("the data disk has")


def test_read_only_database_gives_503_with_a_reason(tmp_path):
    writable = Settings(data_dir=tmp_path, database_url=None, redis_url=None)
    create_app(writable)  # a migrated database
    path = tmp_path / "navstudy.db"
    read_only = Settings(data_dir=tmp_path, redis_url=None,
                         database_url=f"sqlite:///file:{path}?mode=ro&uri=true")
    client = TestClient(create_app(read_only, migrate=False), raise_server_exceptions=False)
    with client:
        r = client.get("/readyz")
        assert r.status_code == 503
        assert r.json()["checks"]["database"]["detail"] == (
            "the database is read-only: nothing can be saved until it is writable again")
        assert r.json()["detail"].startswith("database: the database is read-only")
        r = client.post(f"{API}/auth/login", json={"username": "x", "password": "y"})
        assert r.status_code == 503, r.text  # recording the failure needs a write
        assert r.json() == {"detail": "the database is read-only: nothing can be saved until "
                                      "it is writable again"}
