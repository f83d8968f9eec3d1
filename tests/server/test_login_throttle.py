"""Issue 19, item 3: failed logins are throttled per username and per client (429 with
Retry-After), and an unknown username costs the same password hashing as a wrong password."""

from __future__ import annotations

import hashlib
from datetime import timedelta

import pytest
from fastapi.testclient import TestClient
from sqlalchemy import update

from server.app import create_app
from server.db import session_scope
from server.models import utcnow
from server.models.hardening_auth import LoginFailure
from server.services.accounts import create_experimenter
from server.settings import Settings
from tests.server.conftest import API

LOGIN = f"{API}/auth/login"


@pytest.fixture
def app_client(tmp_path):
    settings = Settings(data_dir=tmp_path, database_url=None, redis_url=None,
                        login_max_failures_user=3, login_max_failures_client=5,
                        login_window_s=600)
    client = TestClient(create_app(settings), raise_server_exceptions=False)
    with session_scope(settings.db_url) as db:
        create_experimenter(db, username="alice", password="alice password")
        create_experimenter(db, username="bob", password="bob password")
    yield settings, client
    client.close()


def _login(client: TestClient, username: str, password: str):
    return client.post(LOGIN, json={"username": username, "password": password})


def test_repeated_failures_for_a_username_get_429(app_client):
    settings, client = app_client
    for _ in range(3):
        r = _login(client, "alice", "wrong")
        assert (r.status_code, r.json()["detail"]) == (401, "wrong username or password")
    r = _login(client, "alice", "wrong")
    assert r.status_code == 429
    retry = int(r.headers["retry-after"])
    assert 590 <= retry <= 600
    assert r.json()["detail"] == f"too many failed logins; try again in {retry} s"
    # the right password is refused too while the username is locked: guessing cannot go on
    assert _login(client, "alice", "alice password").status_code == 429
    # another account from the same client is still served (its own count; client count 3)
    assert _login(client, "bob", "bob password").status_code == 200
    # once the failures are older than the window, alice logs in again
    with session_scope(settings.db_url) as db:
        db.execute(update(LoginFailure).values(at=utcnow() - timedelta(seconds=601)))
    assert _login(client, "alice", "alice password").status_code == 200


def test_one_client_trying_many_usernames_gets_429(app_client):
    _, client = app_client
    for i in range(5):
        assert _login(client, f"guess{i}", "wrong").status_code == 401
    r = _login(client, "guess-next", "wrong")
    assert r.status_code == 429 and int(r.headers["retry-after"]) >= 1
    assert _login(client, "bob", "bob password").status_code == 429  # the client is locked


def test_unknown_username_costs_the_same_hashing(app_client, monkeypatch):
    """The time an answer takes is the scrypt it runs: the same count and cost for both."""
    _, client = app_client
    calls: list[tuple[int, int, int]] = []
    real = hashlib.scrypt

    def counting(password, *, salt, n, r, p, dklen=64, **kw):
        calls.append((n, r, p))
        return real(password, salt=salt, n=n, r=r, p=p, dklen=dklen, **kw)

    monkeypatch.setattr(hashlib, "scrypt", counting)
    assert _login(client, "alice", "wrong").status_code == 401
    wrong_password = list(calls)
    calls.clear()
    assert _login(client, "nobody", "wrong").status_code == 401
    unknown_user = list(calls)
    assert wrong_password == unknown_user == [(2**14, 8, 1)]
