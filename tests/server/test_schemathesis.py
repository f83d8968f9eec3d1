"""Issue 19, Must show: schemathesis over the whole OpenAPI finds no 5xx and no schema violation.

A real uvicorn server on a fresh database with a study, a participant and an experimenter;
schemathesis (CLI, fixed seed) runs every phase: examples, coverage, fuzzing and stateful
(the links it infers between operations), once with an experimenter token and once without
any. Each run has a budget of 55 s (``--max-time``), so the two stay within 2 minutes.

Checks: no server error, and every status, content type, header and body as documented (who
may reach what is the auth-matrix test's job). ``/auth/logout`` is left out of
the run with the token, since it would revoke the token the rest of the run uses (it is
tested in test_hardening_http.py).
"""

from __future__ import annotations

import json
import re
import subprocess
import sys
from pathlib import Path

import pytest
from fastapi.testclient import TestClient

from server.app import create_app
from server.db import session_scope
from server.services.accounts import create_experimenter
from server.settings import Settings
from tests.server._live import live_server
from tests.server.conftest import API

ST = Path(sys.executable).with_name("st")
CHECKS = ("not_a_server_error,status_code_conformance,content_type_conformance,"
          "response_headers_conformance,response_schema_conformance")
SEED = 19


@pytest.fixture(scope="module")
def live(tmp_path_factory):
    data = tmp_path_factory.mktemp("schemathesis")
    # fuzzed logins must not lock the test's own account out
    settings = Settings(data_dir=data, database_url=None, redis_url=None,
                        login_max_failures_user=10**6, login_max_failures_client=10**6)
    app = create_app(settings)
    with session_scope(settings.db_url) as db:
        create_experimenter(db, username="alice", password="alice password")
    client = TestClient(app)
    token = client.post(f"{API}/auth/login", json={"username": "alice",
                                                    "password": "alice password"}).json()
    headers = {"Authorization": f"Bearer {token['token']}"}
    study = client.post(f"{API}/studies", json={"name": "fuzzed"}, headers=headers).json()
    client.post(f"{API}/studies/{study['id']}/participants", json={}, headers=headers)
    with live_server(app) as base:
        yield base, token["token"]
    client.close()


def _run(base: str, cwd: Path, *extra: str) -> str:
    if not ST.exists():
        pytest.fail(f"schemathesis is a dev dependency: {ST} is missing (pip install -e .[dev])")
    r = subprocess.run([str(ST), "run", f"{base}/openapi.json", "--seed", str(SEED),
                        "--max-examples", "5", "--max-time", "55", "--no-shrink",
                        "--request-timeout", "30",  # a loaded machine processes strokes slowly
                        "--phases", "examples,coverage,fuzzing,stateful",
                        "--output-truncate", "true", *extra],
                       capture_output=True, text=True, timeout=110,
                       cwd=cwd)  # st keeps its cache in .schemathesis/ of its directory
    out = r.stdout + r.stderr
    assert r.returncode == 0, out[-8000:]
    counts = re.search(r"(\d+) generated, (\d+) passed", out)
    assert counts is not None, out[-4000:]
    assert int(counts[1]) >= 50 and counts[1] == counts[2], out[-4000:]
    summary = out.split("SUMMARY")[-1]
    assert "✅ Stateful" in summary and "❌" not in summary, out[-4000:]
    return out


def test_schemathesis_with_an_experimenter_token(live, tmp_path):
    base, token = live
    har = tmp_path / "requests.har"
    _run(base, tmp_path, "--checks", CHECKS, "-H", f"Authorization: Bearer {token}",
         "--exclude-path", f"{API}/auth/logout", "--report", "har",
         "--report-har-path", str(har))
    # the token worked throughout: every request that carried it got past authentication,
    # except a fuzzed login (whose password is wrong). Read from the requests themselves, not
    # from schemathesis's "only 401/403" summary: its coverage phase also sends each operation
    # once without the header, and on a loaded machine the time budget can end an operation's
    # cases right after that one.
    entries = json.loads(har.read_text())["log"]["entries"]
    with_token = [e for e in entries
                  if any(h["name"].lower() == "authorization" for h in e["request"]["headers"])]
    assert len(with_token) >= 50
    refused = sorted({e["request"]["url"] for e in with_token
                      if e["response"]["status"] == 401
                      and not e["request"]["url"].endswith(f"{API}/auth/login")})
    assert refused == [], refused[:10]


def test_schemathesis_without_a_token(live, tmp_path):
    _run(live[0], tmp_path, "--checks", CHECKS)
