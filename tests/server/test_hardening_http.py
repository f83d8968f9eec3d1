"""Issue 19, items 2 and 6: no pre-auth denial of service; tokens revocable; security headers.

Item 2 is tested on a real uvicorn socket: a request that declares a 50 MB body but sends none
must get its 401 (anonymous) or 413 (too large) at once, which only a server that answers
before reading the body can do (one that reads first waits for bytes that never come).
"""

from __future__ import annotations

import json
import socket
from datetime import timedelta

from sqlalchemy import update

from demos.processing import MAX_POINTS
from server.db import session_scope
from server.guards import STROKE_BODY_MAX
from server.models import ApiToken, Demonstration, Experimenter, Participant, utcnow
from server.services.accounts import create_experimenter
from tests.server._live import live_server
from tests.server.conftest import API, bearer

FIFTY_MB = 50 * 2**20


def _raw_post(base: str, path: str, length: int, token: str | None = None) -> tuple[int, dict]:
    """POST headers declaring ``length`` body bytes, send none, read the answer (10 s max)."""
    host, port = base.removeprefix("http://").split(":")
    auth = f"Authorization: Bearer {token}\r\n" if token else ""
    with socket.create_connection((host, int(port)), timeout=10) as sock:
        sock.sendall(f"POST {path} HTTP/1.1\r\nHost: {host}\r\nContent-Type: application/json"
                     f"\r\nContent-Length: {length}\r\n{auth}\r\n".encode())
        data = b""
        while b"\r\n\r\n" not in data or len(data.partition(b"\r\n\r\n")[2]) < int(
                data.split(b"content-length: ")[1].split(b"\r\n")[0]
                if b"content-length: " in data else 0):
            chunk = sock.recv(65536)  # a server waiting for the body times out here
            if not chunk:
                break
            data += chunk
    head, _, body = data.partition(b"\r\n\r\n")
    return int(head.split(b" ")[1]), json.loads(body)


def test_anonymous_50mb_body_gets_401_without_being_read(server):
    study = server.study()
    p = server.participant(study["id"])
    path = f"{API}/participants/{p.id}/demonstrations"
    with live_server(server.client.app) as base:
        status, body = _raw_post(base, path, FIFTY_MB)
        assert status == 401
        assert body["detail"].startswith("missing bearer token")
        status, body = _raw_post(base, path, FIFTY_MB, token="not-a-token")
        assert (status, body["detail"]) == (401, "invalid or expired token")
        # a valid token, but far over the route's limit: 413 before reading, with the limit
        status, body = _raw_post(base, path, FIFTY_MB, token=p.token)
        assert status == 413
        assert body["detail"] == (f"request body too large: {FIFTY_MB} bytes, this route "
                                  f"accepts at most {STROKE_BODY_MAX} bytes")
        status, body = _raw_post(base, f"{API}/studies", 10**6, token=server.exp[
            "Authorization"].split()[1])
        assert status == 413 and "at most 65536 bytes" in body["detail"]


def test_chunked_body_is_cut_at_the_limit(server):
    def chunks():
        for _ in range(100):
            yield b" " * 4096  # 400 KiB of whitespace, no Content-Length

    r = server.client.post(f"{API}/studies", content=chunks(),
                           headers={**server.exp, "Content-Type": "application/json"})
    assert r.status_code == 413
    assert r.json()["detail"] == ("request body too large: more, this route accepts at most "
                                  "65536 bytes")
    assert server.count(Experimenter) == 1  # nothing else happened


def test_stroke_point_cap_is_enforced_before_decoding(server, strokes):
    study = server.study()
    p = server.participant(study["id"])
    path = f"{API}/participants/{p.id}/demonstrations"
    # 10^6 points: over the stroke route's body limit
    huge = '{"layout": "room", "scenario": 0, "points": [' + ",".join(
        ["[1.5,2.5,0.2]"] * 10**6) + "]}"
    r = server.client.post(path, content=huge, headers={**p.headers,
                                                        "Content-Type": "application/json"})
    assert r.status_code == 413
    # compact points: within the body limit but over the cap; refused by counting, not parsing
    over = '{"layout": "room", "scenario": 0, "points": [' + ",".join(
        ["[1,2,0.2]"] * (MAX_POINTS + 1)) + "]}"
    assert len(over) < STROKE_BODY_MAX
    r = server.client.post(path, content=over, headers={**p.headers,
                                                        "Content-Type": "application/json"})
    assert r.status_code == 422
    assert r.json()["detail"] == (f"points: a stroke has at most {MAX_POINTS} points. Draw it "
                                  "again in one go.")
    assert server.count(Demonstration) == 0
    server.demo(p, strokes[0])  # a real stroke still goes through the guard
    assert server.count(Demonstration) == 1


def test_security_headers(server):
    r = server.client.post(f"{API}/auth/login", json={"username": server.username,
                                                       "password": server.password})
    assert r.status_code == 200
    assert r.headers["cache-control"] == "no-store"  # the response carries a token
    assert r.headers["x-content-type-options"] == "nosniff"
    assert r.headers["content-security-policy"] == "default-src 'none'; frame-ancestors 'none'"
    study = server.study()
    r = server.client.post(f"{API}/studies/{study['id']}/participants", json={},
                           headers=server.exp)
    assert r.status_code == 201 and "invite_token" in r.json()
    assert r.headers["cache-control"] == "no-store"
    for page in ("/docs", "/redoc"):
        r = server.client.get(page)
        assert r.status_code == 200
        csp = r.headers["content-security-policy"]
        assert "default-src 'self'" in csp and "script-src" not in csp  # no inline script
        assert r.headers["x-content-type-options"] == "nosniff"


def test_logout_revokes_the_token(server):
    r = server.client.post(f"{API}/auth/login", json={"username": server.username,
                                                       "password": server.password})
    headers = bearer(r.json()["token"])
    assert server.client.get(f"{API}/studies", headers=headers).status_code == 200
    assert server.client.post(f"{API}/auth/logout", headers=headers).status_code == 204
    r = server.client.get(f"{API}/studies", headers=headers)
    assert (r.status_code, r.json()["detail"]) == (401, "invalid or expired token")
    assert server.client.get(f"{API}/studies", headers=server.exp).status_code == 200


def test_admin_revokes_every_token_of_an_account(server):
    with session_scope(server.settings.db_url) as db:
        create_experimenter(db, username="root", password="admin password")
        db.execute(update(Experimenter).where(Experimenter.username == "root")
                   .values(is_admin=True))
    admin = bearer(server.client.post(f"{API}/auth/login", json={
        "username": "root", "password": "admin password"}).json()["token"])
    # an ordinary experimenter may not revoke
    r = server.client.post(f"{API}/auth/revoke", json={"username": "root"}, headers=server.exp)
    assert r.status_code == 403 and "admin" in r.json()["detail"]
    r = server.client.post(f"{API}/auth/revoke", json={"username": server.username},
                           headers=admin)
    assert r.status_code == 200 and r.json() == {"username": server.username, "revoked": 1}
    assert server.client.get(f"{API}/studies", headers=server.exp).status_code == 401
    r = server.client.post(f"{API}/auth/revoke", json={"username": "nobody"}, headers=admin)
    assert r.status_code == 404


def test_experimenter_tokens_always_expire(server):
    with session_scope(server.settings.db_url) as db:  # a token stored without an expiry
        db.execute(update(ApiToken).values(expires_at=None))
    assert server.client.get(f"{API}/studies", headers=server.exp).status_code == 401


def test_invites_live_for_the_study_lifetime(server):
    study = server.study()
    p = server.participant(study["id"])
    sessions = f"{API}/participants/{p.id}/demonstrations"
    r = server.client.get(f"{API}/auth/studies/{study['id']}/invite-lifetime",
                          headers=server.exp)
    assert r.json() == {"days": server.settings.invite_ttl_days}
    # 59 days after enrolment (default 60): the second appointment still works
    with session_scope(server.settings.db_url) as db:
        db.execute(update(Participant).values(created_at=utcnow() - timedelta(days=59)))
    assert server.client.get(sessions, headers=p.headers).status_code == 200
    r = server.client.put(f"{API}/auth/studies/{study['id']}/invite-lifetime",
                          json={"days": 30}, headers=server.exp)
    assert r.status_code == 200 and r.json() == {"days": 30.0}
    r = server.client.get(sessions, headers=p.headers)
    assert (r.status_code, r.json()["detail"]) == (401, "invalid or expired token")
    r = server.client.put(f"{API}/auth/studies/{study['id']}/invite-lifetime",
                          json={"days": 0}, headers=server.exp)
    assert r.status_code == 422
