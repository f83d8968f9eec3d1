"""Fixtures of the server tests: a real app on a real database, real logins, persona strokes.

Nothing is mocked. Every server lives in its own data dir (``Settings(data_dir=...)``) with its
own database and huey queue file; training jobs are only ever enqueued (no worker runs here).
``server`` and ``shared_server`` run every test that uses them twice: on a SQLite file and on a
fresh PostgreSQL database of a throwaway cluster (``tests/conftest.py``).

``Server`` bundles the settings, a ``TestClient`` and an experimenter's bearer headers, plus
helpers that go through the HTTP API (studies, participants, demos, surveys, jobs) or, where no
endpoint exists (epoch metrics, policies, demographics), insert rows directly.
"""

from __future__ import annotations

import contextlib
import itertools
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import httpx
import pytest
from _services import DATABASES
from fastapi.testclient import TestClient
from sqlalchemy import func, select

from demos.personas import persona_strokes
from demos.stroke import Stroke
from server.app import create_app
from server.db import get_engine, session_scope
from server.models import Base, EpochMetric, Policy
from server.services.accounts import create_experimenter
from server.services.training import job_dir
from server.settings import Settings

API = "/api/v1"
EXP_USER, EXP_PASSWORD = "alice", "correct horse battery"
DEMO_INTERFACE_ANSWERS = {"comfortable_interaction": 4, "intuitive_drawing": 5,
                          "liked_environments": 3}
EVALUATION_ANSWERS = {"q1_comfort": 4, "q2_unpleasant_closeness": 2,
                      "q3_preference_reflected": 5}
POLICY_FILES = {"config.json": b'{"seed": 0}\n', "policy.onnx": b"\x08\x07fake-onnx",
                "policy.ts": b"PK\x03\x04fake-torchscript"}

# Every response any Server client saw during the current test (checked for 5xx below).
_RESPONSES: list[tuple[str, str, int]] = []


def _record(response: httpx.Response) -> None:
    _RESPONSES.append((response.request.method, str(response.request.url.path),
                       response.status_code))


@pytest.fixture(autouse=True)
def no_server_errors(request: pytest.FixtureRequest):
    """No response of any Server client in any test is a 5xx.

    (Tests marked xfail for a known server error assert the status themselves.)
    """
    _RESPONSES.clear()
    yield
    errors = [r for r in _RESPONSES if r[2] >= 500]
    _RESPONSES.clear()
    if request.node.get_closest_marker("xfail") is None:
        assert not errors, f"server errors: {errors}"


def bearer(token: str) -> dict[str, str]:
    return {"Authorization": f"Bearer {token}"}


@dataclass
class Participant:
    id: int
    code: str
    token: str
    invite_url: str

    @property
    def headers(self) -> dict[str, str]:
        return bearer(self.token)


@dataclass
class Server:
    settings: Settings
    client: TestClient
    exp: dict[str, str]  # the experimenter's bearer headers
    strokes: list[Stroke] = field(repr=False)
    username: str = EXP_USER
    password: str = EXP_PASSWORD
    _names: itertools.count = field(default_factory=lambda: itertools.count(1))

    # -- HTTP helpers (each asserts the expected status and returns the JSON) ---------------
    def study(self, name: str | None = None, **body: Any) -> dict:
        name = name or f"study {next(self._names)}"
        r = self.client.post(f"{API}/studies", json={"name": name, **body}, headers=self.exp)
        assert r.status_code == 201, r.text
        return r.json()

    def participant(self, study_id: int, code: str | None = None) -> Participant:
        body = {} if code is None else {"code": code}
        r = self.client.post(f"{API}/studies/{study_id}/participants", json=body,
                             headers=self.exp)
        assert r.status_code == 201, r.text
        d = r.json()
        return Participant(d["id"], d["code"], d["invite_token"], d["invite_url"])

    def demo(self, p: Participant, stroke: Stroke | None = None,
             session_id: int | None = None) -> dict:
        stroke = stroke or self.strokes[0]
        params = {} if session_id is None else {"session_id": session_id}
        r = self.client.post(f"{API}/participants/{p.id}/demonstrations",
                             json=stroke.model_dump(), params=params, headers=p.headers)
        assert r.status_code == 201, r.text
        return r.json()

    def session(self, p: Participant, kind: str = "demonstration") -> dict:
        r = self.client.post(f"{API}/participants/{p.id}/sessions", json={"kind": kind},
                             headers=p.headers)
        assert r.status_code == 201, r.text
        return r.json()

    def survey(self, p: Participant, questionnaire: str, answers: dict,
               condition: str | None = None, session_id: int | None = None) -> dict:
        body = {"questionnaire": questionnaire, "answers": answers, "condition": condition,
                "session_id": session_id}
        r = self.client.post(f"{API}/participants/{p.id}/surveys", json=body,
                             headers=p.headers)
        assert r.status_code == 201, r.text
        return r.json()

    def job(self, p: Participant, layout: str = "room", **body: Any) -> dict:
        r = self.client.post(f"{API}/participants/{p.id}/training-jobs",
                             json={"layout": layout, **body}, headers=self.exp)
        assert r.status_code == 202, r.text
        return r.json()

    # -- direct DB helpers (no endpoint writes these) -------------------------------------
    def add_metrics(self, job_id: int, epochs: int) -> None:
        with session_scope(self.settings.db_url) as db:
            db.add_all([EpochMetric(job_id=job_id, epoch=e,
                                    values={"epoch": e, "actor_loss": -0.1 * e})
                        for e in range(epochs)])

    def add_policy(self, participant_id: int, job_id: int, layout: str = "room") -> int:
        """A Policy row whose directory (the job's dir under the data dir) holds files."""
        directory = job_dir(self.settings, job_id)
        directory.mkdir(parents=True, exist_ok=True)
        for name, content in POLICY_FILES.items():
            (directory / name).write_bytes(content)
        (directory / "checkpoint.pt").write_bytes(b"checkpoint")
        with session_scope(self.settings.db_url) as db:
            policy = Policy(participant_id=participant_id, job_id=job_id, layout=layout,
                            directory=str(directory.relative_to(self.settings.data_dir)),
                            config={"seed": 0}, demo_set_hash="0" * 64, seed=0,
                            code_version="test", fidelity={"success_rate": 1.0})
            db.add(policy)
            db.flush()
            return policy.id

    def count(self, model: type[Base], **where: Any) -> int:
        with session_scope(self.settings.db_url) as db:
            q = select(func.count()).select_from(model)
            for k, v in where.items():
                q = q.where(getattr(model, k) == v)
            return db.scalar(q)

    def populate(self, p: Participant) -> dict[str, int]:
        """Give ``p`` one of everything: a session, a demo, survey answers, a job with epoch
        metrics, and a policy with files. Returns the ids."""
        s = self.session(p)
        demo = self.demo(p, session_id=s["id"])
        self.survey(p, "demo_interface", DEMO_INTERFACE_ANSWERS, session_id=s["id"])
        job = self.job(p, overrides={"epochs": 3})
        self.add_metrics(job["id"], 3)
        policy_id = self.add_policy(p.id, job["id"])
        return {"session": s["id"], "demo": demo["id"], "job": job["id"], "policy": policy_id}


def make_server(data_dir: Path, strokes: list[Stroke], database_url: str | None = None) -> Server:
    """A server in ``data_dir`` on ``database_url`` (None: a SQLite file in ``data_dir``)."""
    settings = Settings(data_dir=data_dir, database_url=database_url, redis_url=None)
    client = TestClient(create_app(settings), raise_server_exceptions=False)
    client.event_hooks = {"request": [], "response": [_record]}
    with session_scope(settings.db_url) as db:
        create_experimenter(db, username=EXP_USER, password=EXP_PASSWORD)
    r = client.post(f"{API}/auth/login", json={"username": EXP_USER, "password": EXP_PASSWORD})
    assert r.status_code == 200, r.text
    return Server(settings, client, bearer(r.json()["token"]), strokes)


@pytest.fixture(scope="session")
def strokes() -> list[Stroke]:
    """The front-curve persona's strokes in the room layout (drawn once, ~1 s)."""
    return persona_strokes("front-curve", "room")


@contextlib.contextmanager
def _database_env(srv: Server) -> Iterator[None]:
    """While the server lives, a CLI run in this process (``main([...])``, with the test's
    ``NAVSTUDY_DATA_DIR``) reaches the server's database, PostgreSQL included."""
    with pytest.MonkeyPatch.context() as mp:
        if srv.settings.database_url:
            mp.setenv("NAVSTUDY_DATABASE_URL", srv.settings.database_url)
        else:
            mp.delenv("NAVSTUDY_DATABASE_URL", raising=False)
        yield


def _close(srv: Server) -> None:
    srv.client.close()
    if srv.settings.database_url:  # PostgreSQL: give the pooled connections back at once
        get_engine(srv.settings.database_url).dispose()


@pytest.fixture(params=DATABASES)
def server(request: pytest.FixtureRequest, tmp_path: Path, strokes: list[Stroke],
           new_database_url: Callable[[str], str | None]):
    """A fresh server (own database and data dir) for one test, on each database."""
    srv = make_server(tmp_path / "data", strokes, new_database_url(request.param))
    with _database_env(srv):
        yield srv
    _close(srv)


@pytest.fixture(scope="module", params=DATABASES)
def shared_server(request: pytest.FixtureRequest, tmp_path_factory: pytest.TempPathFactory,
                  strokes: list[Stroke], new_database_url: Callable[[str], str | None]):
    """One server per database for a whole test module (tests keep to their own
    studies/participants)."""
    srv = make_server(tmp_path_factory.mktemp("shared") / "data", strokes,
                      new_database_url(request.param))
    with _database_env(srv):
        yield srv
    _close(srv)
