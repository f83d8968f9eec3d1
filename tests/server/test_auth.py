"""Who may call what: the auth matrix of every endpoint, logins, expiry, hashed tokens."""

from __future__ import annotations

import sqlite3
from dataclasses import dataclass
from datetime import timedelta
from typing import Any

import pytest
from _services import pg_dump
from sqlalchemy import select, update

from server.db import session_scope
from server.models import ApiToken, Base, Participant, TrainingJob, utcnow
from server.security import token_hash

API = "/api/v1"
PASSWORD = "correct horse battery"  # the conftest experimenter's (alice)
DEMO_INTERFACE_ANSWERS = {"comfortable_interaction": 4, "intuitive_drawing": 5,
                          "liked_environments": 3}


def bearer(token: str) -> dict[str, str]:
    return {"Authorization": f"Bearer {token}"}


@dataclass
class World:
    srv: Any  # conftest.Server
    study_id: int
    a: Any  # conftest.Participant
    b: Any
    ids: dict[str, dict[str, int]]  # participant code -> resource ids


@pytest.fixture(scope="module")
def world(shared_server) -> World:
    srv = shared_server
    study = srv.study("auth matrix")
    a, b = srv.participant(study["id"], "ALPHA-1"), srv.participant(study["id"], "BRAVO-2")
    return World(srv, study["id"], a, b, {p.code: srv.populate(p) for p in (a, b)})


def snapshot(srv, participant_id: int) -> dict[str, Any]:
    """Every row that belongs to a participant, table by table (to prove nothing changed)."""
    out: dict[str, Any] = {}
    with session_scope(srv.settings.db_url) as db:
        for table in Base.metadata.sorted_tables:
            if "participant_id" in table.c:
                rows = db.execute(select(table).where(table.c.participant_id == participant_id)
                                  .order_by(table.c.id)).fetchall()
                out[table.name] = [tuple(r) for r in rows]
        out["participant"] = tuple(db.execute(select(Base.metadata.tables["participant"]).where(
            Base.metadata.tables["participant"].c.id == participant_id)).one())
    return out


# -- participant-scoped endpoints -----------------------------------------------------------
# (name, method, path template, body, status a participant gets on another one's resource)
# Paths are filled from the ids of the participant whose resource it is.
SCOPED = [
    ("get_participant", "GET", "/participants/{pid}", None, 403),
    ("consent", "POST", "/participants/{pid}/consent", None, 403),
    ("submit_demo", "POST", "/participants/{pid}/demonstrations", "stroke", 403),
    ("list_demos", "GET", "/participants/{pid}/demonstrations", None, 403),
    ("patch_demo", "PATCH", "/demonstrations/{demo}", {"kept": True}, 404),
    ("submit_survey", "POST", "/participants/{pid}/surveys",
     {"questionnaire": "demo_interface", "answers": DEMO_INTERFACE_ANSWERS}, 403),
    ("start_session", "POST", "/participants/{pid}/sessions", {"kind": "evaluation"}, 403),
    ("end_session", "POST", "/participants/{pid}/sessions/{session}/end", None, 403),
    ("get_job", "GET", "/training-jobs/{job}", None, 404),
    ("job_metrics", "GET", "/training-jobs/{job}/metrics", None, 404),
    ("get_policy", "GET", "/policies/{policy}", None, 404),
    ("policy_file", "GET", "/policies/{policy}/files/config", None, 404),
]
SCOPED_IDS = [s[0] for s in SCOPED]


def call(w: World, spec: tuple, owner, headers: dict[str, str] | None):
    _, method, template, body, _ = spec
    ids = w.ids[owner.code]
    path = template.format(pid=owner.id, **ids)
    if body == "stroke":
        body = w.srv.strokes[1].model_dump()
    return w.srv.client.request(method, API + path, json=body, headers=headers or {})


@pytest.mark.parametrize("spec", SCOPED, ids=SCOPED_IDS)
def test_scoped_without_token_is_401(world: World, spec: tuple) -> None:
    before = snapshot(world.srv, world.a.id)
    r = call(world, spec, world.a, None)
    assert r.status_code == 401, r.text
    assert r.headers["www-authenticate"] == "Bearer"
    assert "bearer token" in r.json()["detail"]
    assert snapshot(world.srv, world.a.id) == before


@pytest.mark.parametrize("spec", SCOPED, ids=SCOPED_IDS)
@pytest.mark.parametrize("token", ["garbage", "x" * 43, ""], ids=["short", "token-like", "empty"])
def test_scoped_with_a_bad_token_is_401(world: World, spec: tuple, token: str) -> None:
    before = snapshot(world.srv, world.a.id)
    r = call(world, spec, world.a, bearer(token))
    assert r.status_code == 401, r.text
    assert r.json()["detail"]
    assert snapshot(world.srv, world.a.id) == before


@pytest.mark.parametrize("spec", SCOPED, ids=SCOPED_IDS)
def test_scoped_with_another_participants_token(world: World, spec: tuple) -> None:
    """A's invite token on B's resources: refused (403 or, where the id is not
    participant-scoped in the path, 404 so ids are not confirmed), and B is untouched."""
    expected = spec[4]
    before = snapshot(world.srv, world.b.id)
    r = call(world, spec, world.b, world.a.headers)
    assert r.status_code == expected, r.text
    body = r.json()
    assert set(body) == {"detail"}
    assert world.b.code not in r.text
    if expected == 404:
        assert "not found" in body["detail"]
    else:
        assert "own data" in body["detail"]
    assert snapshot(world.srv, world.b.id) == before


@pytest.mark.parametrize("spec", SCOPED, ids=SCOPED_IDS)
def test_scoped_with_own_token_is_2xx(world: World, spec: tuple) -> None:
    r = call(world, spec, world.a, world.a.headers)
    assert 200 <= r.status_code < 300, r.text
    assert world.b.code not in r.text


@pytest.mark.parametrize("spec", SCOPED, ids=SCOPED_IDS)
def test_scoped_with_experimenter_token_is_2xx(world: World, spec: tuple) -> None:
    r = call(world, spec, world.a, world.srv.exp)
    assert 200 <= r.status_code < 300, r.text


def test_own_resources_hold_own_data(world: World) -> None:
    c, a = world.srv.client, world.a
    assert c.get(f"{API}/participants/{a.id}", headers=a.headers).json()["code"] == a.code
    demos = c.get(f"{API}/participants/{a.id}/demonstrations", headers=a.headers).json()
    assert demos and {d["participant_id"] for d in demos} == {a.id}
    job = c.get(f"{API}/training-jobs/{world.ids[a.code]['job']}", headers=a.headers).json()
    assert job["participant_id"] == a.id
    assert job["policy_id"] == world.ids[a.code]["policy"]
    metrics = c.get(f"{API}/training-jobs/{job['id']}/metrics", headers=a.headers).json()
    assert [m["epoch"] for m in metrics] == [0, 1, 2]
    policy = c.get(f"{API}/policies/{job['policy_id']}", headers=a.headers).json()
    assert policy["participant_id"] == a.id
    assert set(policy["files"]) == {"onnx", "torchscript", "config"}
    f = c.get(f"{API}/policies/{job['policy_id']}/files/onnx", headers=a.headers)
    assert f.status_code == 200
    assert f.content == b"\x08\x07fake-onnx"


# -- experimenter-only endpoints ------------------------------------------------------------
EXPERIMENTER_ONLY = [
    ("create_study", "POST", "/studies", {"name": "not allowed"}),
    ("list_studies", "GET", "/studies", None),
    ("get_study", "GET", "/studies/{study}", None),
    ("create_participant", "POST", "/studies/{study}/participants", {}),
    ("list_participants", "GET", "/studies/{study}/participants", None),
    ("withdraw", "DELETE", "/participants/{pid}", None),
    ("create_job", "POST", "/participants/{pid}/training-jobs", {"layout": "room"}),
    ("cancel_job", "POST", "/training-jobs/{job}/cancel", None),
    ("export", "GET", "/studies/{study}/export/surveys", None),
]
EXP_IDS = [s[0] for s in EXPERIMENTER_ONLY]


def call_exp_only(w: World, spec: tuple, headers: dict[str, str] | None):
    _, method, template, body = spec
    path = template.format(study=w.study_id, pid=w.a.id, **w.ids[w.a.code])
    return w.srv.client.request(method, API + path, json=body, headers=headers or {})


def _state(w: World) -> tuple:
    with session_scope(w.srv.settings.db_url) as db:
        return (snapshot(w.srv, w.a.id), db.scalar(select(TrainingJob.status).where(
            TrainingJob.id == w.ids[w.a.code]["job"])),
            len(db.scalars(select(Participant)).all()),
            w.srv.client.get(f"{API}/studies", headers=w.srv.exp).json())


@pytest.mark.parametrize("spec", EXPERIMENTER_ONLY, ids=EXP_IDS)
def test_experimenter_only_without_token_is_401(world: World, spec: tuple) -> None:
    before = _state(world)
    r = call_exp_only(world, spec, None)
    assert r.status_code == 401, r.text
    assert _state(world) == before


@pytest.mark.parametrize("spec", EXPERIMENTER_ONLY, ids=EXP_IDS)
def test_experimenter_only_with_invite_token_is_403(world: World, spec: tuple) -> None:
    before = _state(world)
    r = call_exp_only(world, spec, world.a.headers)  # even on the participant's own records
    assert r.status_code == 403, r.text
    assert r.json() == {"detail": "this needs an experimenter login"}
    assert _state(world) == before


@pytest.mark.parametrize("spec", EXPERIMENTER_ONLY, ids=EXP_IDS)
def test_experimenter_only_with_a_bad_token_is_401(world: World, spec: tuple) -> None:
    r = call_exp_only(world, spec, bearer("not-a-token"))
    assert r.status_code == 401, r.text


def test_public_endpoints_need_no_token(world: World) -> None:
    c = world.srv.client
    for path in ("/layouts", "/layouts/room", "/questionnaires"):
        assert c.get(API + path).status_code == 200


# -- logins ---------------------------------------------------------------------------------
def login(srv, username: str, password: str):
    return srv.client.post(f"{API}/auth/login", json={"username": username, "password": password})


def test_login_gives_a_working_expiring_token(shared_server) -> None:
    r = login(shared_server, shared_server.username, shared_server.password)
    assert r.status_code == 200
    body = r.json()
    assert body["token_type"] == "bearer" and len(body["token"]) >= 40
    assert shared_server.client.get(f"{API}/studies",
                                    headers=bearer(body["token"])).status_code == 200
    with session_scope(shared_server.settings.db_url) as db:
        row = db.scalar(select(ApiToken).where(ApiToken.token_hash == token_hash(body["token"])))
        ttl = timedelta(hours=shared_server.settings.token_ttl_hours)
        assert abs(row.expires_at - (utcnow() + ttl)) < timedelta(minutes=1)


@pytest.mark.parametrize("username,password", [
    ("alice", "wrong password"), ("nobody", PASSWORD), ("ALICE", PASSWORD)])
def test_wrong_credentials_are_401_with_a_readable_detail(shared_server, username: str,
                                                          password: str) -> None:
    r = login(shared_server, username, password)
    assert r.status_code == 401
    # the same sentence for an unknown user and a wrong password (no user enumeration)
    assert r.json() == {"detail": "wrong username or password"}
    assert r.headers["www-authenticate"] == "Bearer"


@pytest.mark.parametrize("body", [{}, {"username": "alice"}, {"username": "", "password": "x"},
                                  {"username": "alice", "password": PASSWORD, "otp": 1}])
def test_malformed_login_is_422(shared_server, body: dict) -> None:
    r = shared_server.client.post(f"{API}/auth/login", json=body)
    assert r.status_code == 422
    assert r.json()["detail"]


def test_expired_experimenter_token_is_401(shared_server) -> None:
    token = login(shared_server, shared_server.username, shared_server.password).json()["token"]
    c = shared_server.client
    assert c.get(f"{API}/studies", headers=bearer(token)).status_code == 200
    with session_scope(shared_server.settings.db_url) as db:
        db.execute(update(ApiToken).where(ApiToken.token_hash == token_hash(token))
                   .values(expires_at=utcnow() - timedelta(seconds=1)))
    r = c.get(f"{API}/studies", headers=bearer(token))
    assert r.status_code == 401
    assert r.json() == {"detail": "invalid or expired token"}
    # the other (unexpired) experimenter token still works
    assert c.get(f"{API}/studies", headers=shared_server.exp).status_code == 200


def test_tokens_are_stored_hashed(world: World) -> None:
    srv = world.srv
    exp_token = srv.exp["Authorization"].removeprefix("Bearer ")
    secrets = {"experimenter token": exp_token, "invite A": world.a.token,
               "invite B": world.b.token, "password": srv.password}
    if srv.settings.database_url:  # PostgreSQL: every row as pg_dump writes it
        dump = pg_dump(srv.settings.database_url)
    else:
        con = sqlite3.connect(srv.settings.data_dir / "navstudy.db")
        try:
            dump = "\n".join(con.iterdump())
        finally:
            con.close()
    for name, secret in secrets.items():
        assert secret not in dump, f"{name} is stored in plain text"
    for token in (exp_token, world.a.token, world.b.token):
        assert token_hash(token) in dump  # what is stored instead
    # and no file in the data dir (the WAL, the queue) holds a token either
    for path in srv.settings.data_dir.rglob("*"):
        if path.is_file():
            raw = path.read_bytes()
            for name, secret in secrets.items():
                assert secret.encode() not in raw, f"{name} found in {path}"
