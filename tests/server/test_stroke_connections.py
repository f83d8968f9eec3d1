"""Issue 19, item 14: a stroke waiting for (or in) its processing holds no database connection.

Under 24 participants at once, each waiting stroke used to keep the connection its token lookup
had checked out, so the engine's 15 connections ran out and later requests queued for seconds
before their route began (`navstudy bench api`: 2.9 s p50 of the time outside processing).
Here the real processing of one stroke is paused while the test counts the checked-out
connections, then let go."""

from __future__ import annotations

import threading

from fastapi.testclient import TestClient

from server.app import create_app
from server.db import get_engine, session_scope
from server.services import demos
from server.services.participants import create_participant
from server.services.studies import create_study
from server.settings import Settings
from tests.server.conftest import API


def test_a_stroke_in_processing_holds_no_database_connection(tmp_path, strokes, monkeypatch):
    _check(tmp_path, strokes, monkeypatch, with_session=False)


def test_a_stroke_of_a_session_in_processing_holds_no_database_connection(tmp_path, strokes,
                                                                           monkeypatch):
    """With a session id (the scene's and the REST session path), the session check's read is
    handed back too."""
    _check(tmp_path, strokes, monkeypatch, with_session=True)


def _check(tmp_path, strokes, monkeypatch, *, with_session: bool):
    settings = Settings(data_dir=tmp_path, database_url=None, redis_url=None,
                        stroke_processes=0)
    client = TestClient(create_app(settings))
    with session_scope(settings.db_url) as db:
        study = create_study(db, name="connections", actor="test")
        participant, token = create_participant(db, study_id=study.id, actor="test")
        pid = participant.id
    started, release = threading.Event(), threading.Event()
    real = demos.process

    def paused(*args, **kwargs):  # the real processing, after the test has looked
        started.set()
        assert release.wait(60)
        return real(*args, **kwargs)

    monkeypatch.setattr(demos, "process", paused)
    body = strokes[0].model_dump()
    if with_session:
        session = client.post(f"{API}/participants/{pid}/sessions", json={"kind": "demonstration"},
                              headers={"Authorization": f"Bearer {token}"})
        assert session.status_code == 201, session.text
        query = f"?session_id={session.json()['id']}"
    else:
        query = ""
    answers = []
    sender = threading.Thread(target=lambda: answers.append(client.post(
        f"{API}/participants/{pid}/demonstrations{query}", json=body,
        headers={"Authorization": f"Bearer {token}"})))
    sender.start()
    try:
        assert started.wait(60), "the stroke never reached its processing"
        held = get_engine(settings.db_url).pool.checkedout()
    finally:
        release.set()
        sender.join(60)
    assert held == 0, f"{held} database connection(s) held while the stroke was processed"
    assert answers and answers[0].status_code == 201, answers and answers[0].text
    assert "processing;dur=" in answers[0].headers["server-timing"]
    client.close()
