"""Issue 19: the dashboard's form posts (pages outside /api/v1) are size-limited before anything
parses them: 413 with a readable, plain-text detail; a normal form still works."""

from __future__ import annotations

import pytest
from fastapi.testclient import TestClient

from server.app import create_app
from server.dashboard.auth import COOKIE, LOGIN_COOKIE
from server.db import session_scope
from server.models import ApiToken
from server.services.accounts import create_experimenter
from server.settings import Settings

PASSWORD = "form limit password"
LIMIT = 64 * 1024  # Settings.max_body_bytes' default


@pytest.fixture
def client(tmp_path):
    settings = Settings(data_dir=tmp_path, database_url=None, redis_url=None)
    app = create_app(settings)
    with session_scope(settings.db_url) as db:
        create_experimenter(db, username="alice", password=PASSWORD)
    with TestClient(app, follow_redirects=False) as c:
        c.settings = settings
        yield c


def _login_form(client: TestClient, pad: int) -> dict[str, str]:
    r = client.get("/login")
    assert r.status_code == 200
    return {"username": "alice", "password": PASSWORD, "csrf": client.cookies[LOGIN_COOKIE],
            "next": "/", "pad": "x" * pad}


def _tokens(client: TestClient) -> int:
    with session_scope(client.settings.db_url) as db:
        return db.query(ApiToken).count()


def test_an_oversize_form_is_refused_before_it_is_parsed(client):
    # right username, password and CSRF token, and 1 MB of padding: without the limit this
    # form was parsed whole and signed the user in
    r = client.post("/login", data=_login_form(client, 10**6))
    assert r.status_code == 413, r.text[:300]
    assert r.headers["content-type"].startswith("text/plain")
    length = int(r.request.headers["content-length"])
    assert r.text == (f"request body too large: {length} bytes, this route accepts at most "
                      f"{LIMIT} bytes\n")
    assert COOKIE not in r.cookies and _tokens(client) == 0  # nobody was signed in


def test_a_chunked_form_is_cut_at_the_limit(client):
    form = _login_form(client, 0)
    head = "&".join(f"{k}={v}" for k, v in form.items()).encode()

    def chunks():
        yield head
        for _ in range(40):
            yield b"x" * 4096  # 160 KiB more, no Content-Length

    r = client.post("/login", content=chunks(),
                    headers={"Content-Type": "application/x-www-form-urlencoded"})
    assert r.status_code == 413
    assert r.text == f"request body too large: more, this route accepts at most {LIMIT} bytes\n"
    assert _tokens(client) == 0


def test_a_form_within_the_limit_still_signs_in(client):
    r = client.post("/login", data=_login_form(client, 1000))
    assert r.status_code == 303 and r.headers["location"] == "/"
    assert COOKIE in r.cookies and _tokens(client) == 1
