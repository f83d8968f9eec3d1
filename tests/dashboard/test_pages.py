"""Dashboard pages over a real app and SQLite file: sign-in, CSRF, the create form's messages,
the grid's counts and badges, withdrawal's statement."""

from __future__ import annotations

import re

import pytest
from fastapi.testclient import TestClient

from server.app import create_app
from server.dashboard.overview import fidelity_badge
from server.db import session_scope
from server.services.accounts import create_experimenter
from server.settings import Settings

PASSWORD = "pages password 1"


@pytest.fixture
def client(tmp_path):
    settings = Settings(data_dir=tmp_path / "data", database_url=None, redis_url=None)
    app = create_app(settings)
    with session_scope(settings.db_url) as db:
        create_experimenter(db, username="alice", password=PASSWORD)
    with TestClient(app, raise_server_exceptions=False) as c:
        yield c


def _login_csrf(c: TestClient) -> str:
    return re.search(r'name="csrf" value="([^"]+)"', c.get("/login").text).group(1)


def sign_in(c: TestClient) -> str:
    r = c.post("/login", data={"username": "alice", "password": PASSWORD,
                               "csrf": _login_csrf(c)}, follow_redirects=False)
    assert r.status_code == 303 and r.headers["location"] == "/"
    return re.search(r'name="csrf" value="([^"]+)"', c.get("/").text).group(1)


def test_wrong_password_says_so_and_sets_no_session(client) -> None:
    r = client.post("/login", data={"username": "alice", "password": "nope nope",
                                    "csrf": _login_csrf(client)})
    assert r.status_code == 401
    assert "Wrong username or password" in r.text
    assert "navstudy_session" not in client.cookies
    assert client.get("/", follow_redirects=False).headers["location"] == "/login?next=/"


def test_session_cookie_flags_and_sign_out_revokes_it(client) -> None:
    r = client.post("/login", data={"username": "alice", "password": PASSWORD,
                                    "csrf": _login_csrf(client)}, follow_redirects=False)
    cookie = r.headers["set-cookie"]
    assert "HttpOnly" in cookie and "SameSite=strict" in cookie and "Path=/" in cookie
    token = client.cookies["navstudy_session"]
    csrf = re.search(r'name="csrf" value="([^"]+)"', client.get("/").text).group(1)
    assert client.post("/logout", data={"csrf": csrf}, follow_redirects=False).status_code == 303
    stale = TestClient(client.app, cookies={"navstudy_session": token})
    assert stale.get("/", follow_redirects=False).status_code == 303  # revoked, not forgotten


def test_every_action_needs_the_csrf_token(client) -> None:
    csrf = sign_in(client)
    assert client.post("/studies", data={"name": "x"}).status_code == 403
    assert client.post("/studies", data={"name": "x", "csrf": "0" * 64}).status_code == 403
    r = client.post("/studies", data={"name": "x", "csrf": csrf, "layouts": ["room"],
                                      "condition_order": "fixed"}, follow_redirects=False)
    assert r.status_code == 303
    # htmx sends it as a header
    sid = int(r.headers["location"].rsplit("/", 1)[1])
    assert client.post(f"/studies/{sid}/participants", data={"count": "2"}).status_code == 403
    r = client.post(f"/studies/{sid}/participants", data={"count": "2"},
                    headers={"X-CSRF-Token": csrf})
    assert r.status_code == 200 and r.text.count("Copy link") == 2


def test_the_create_form_shows_the_apis_own_messages(client) -> None:
    csrf = sign_in(client)
    r = client.post("/studies", data={"name": "", "demos_per_scenario": "7", "csrf": csrf,
                                      "condition_order": "sometimes"})
    assert r.status_code == 422
    msgs = dict(re.findall(r'id="err-(\w+)" role="alert">([^<]+)', r.text))
    assert msgs["name"] == "String should have at least 1 character"
    assert msgs["demos_per_scenario"] == "Input should be less than or equal to 5"
    assert msgs["layouts"] == "choose at least one layout"
    assert "fixed" in msgs["condition_order"]
    rest = client.post("/api/v1/studies", json={"name": "y", "demos_per_scenario": 7})
    assert rest.status_code == 401  # REST never takes the cookie: it keeps Bearer tokens


def test_grid_counts_new_participants_and_a_withdrawal_says_what_went(client) -> None:
    csrf = sign_in(client)
    r = client.post("/studies", data={"name": "g", "csrf": csrf, "layouts": ["room"],
                                      "condition_order": "fixed", "demos_per_scenario": "3"},
                    follow_redirects=False)
    sid = int(r.headers["location"].rsplit("/", 1)[1])
    client.post(f"/studies/{sid}/participants", data={"count": "3", "csrf": csrf})
    grid = client.get(f"/studies/{sid}/grid").text
    assert grid.count('<tr id="row-') == 3 and "0 / 12" in grid  # 3 per scenario x 4
    pid = int(re.search(r'href="/participants/(\d+)">P01', grid).group(1))
    r = client.post(f"/participants/{pid}/withdraw", data={"code": "P02", "csrf": csrf})
    assert r.status_code == 422 and "nothing was deleted" in r.text
    r = client.post(f"/participants/{pid}/withdraw", data={"code": "P01", "csrf": csrf})
    assert r.status_code == 200 and "P01 is withdrawn" in r.text
    assert client.get(f"/studies/{sid}/grid").text.count('<tr id="row-') == 2


@pytest.mark.parametrize(("demo", "random", "badge"), [
    (1.0, 0.95, "green"), (1.0, 0.94, "amber"), (0.9, 1.0, "amber"), (0.85, 0.85, "amber"),
    (1.0, 0.84, "red"), (0.8, 1.0, "red")])
def test_fidelity_badge_thresholds(demo: float, random: float, badge: str) -> None:
    assert fidelity_badge({"success_demo_starts": demo, "success_random_starts": random}) == badge
    assert fidelity_badge(None) is None


def test_the_create_form_sets_the_demonstration_pair_order(client) -> None:
    """The study form offers the scene's pair order (issue 18.9); a bad value gets the API's
    message, and the chosen design is what the scene draws participants' orders from."""
    from server.db import session_scope
    from server.scene.order import study_design

    csrf = sign_in(client)
    page_html = client.get("/").text
    assert 'id="scene_order"' in page_html and 'for="scene_order"' in page_html
    r = client.post("/studies", data={"name": "o", "csrf": csrf, "layouts": ["room"],
                                      "condition_order": "fixed", "scene_order": "sometimes"})
    assert r.status_code == 422
    msgs = dict(re.findall(r'id="err-(\w+)" role="alert">([^<]+)', r.text))
    assert "counterbalanced" in msgs["scene_order"]
    r = client.post("/studies", data={"name": "o", "csrf": csrf, "layouts": ["room"],
                                      "condition_order": "fixed",
                                      "scene_order": "counterbalanced"}, follow_redirects=False)
    assert r.status_code == 303
    sid = int(r.headers["location"].rsplit("/", 1)[1])
    with session_scope(client.app.state.settings.db_url) as db:
        assert study_design(db, sid) == "counterbalanced"
