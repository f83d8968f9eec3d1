"""Issue 19, item 14: a stroke waiting for (or in) its processing holds no database connection.

Under 24 participants at once, each waiting stroke used to keep the connection its token lookup
had checked out, so the engine's 15 connections ran out and later requests queued for seconds
before their route began (`navstudy bench api`: 2.9 s p50 of the time outside processing).
Here the real processing of one stroke is paused while the test counts the checked-out
connections, then let go."""

from __future__ import annotations

import threading

import pytest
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


def _app_with_participant(tmp_path, *, processes: int):
    """An app on a new SQLite database, and one participant's id and invite token."""
    settings = Settings(data_dir=tmp_path, database_url=None, redis_url=None,
                        stroke_processes=processes)
    app = create_app(settings)  # (migrates the new database)
    with session_scope(settings.db_url) as db:
        study = create_study(db, name="strokes", actor="test")
        participant, token = create_participant(db, study_id=study.id, actor="test")
        return settings, app, participant.id, token


def _check(tmp_path, strokes, monkeypatch, *, with_session: bool):
    settings, app, pid, token = _app_with_participant(tmp_path, processes=0)
    client = TestClient(app)
    started, release = threading.Event(), threading.Event()
    real = demos._process  # the processing itself (here in a request thread: no pool)

    def paused(*args, **kwargs):  # the real processing, after the test has looked
        started.set()
        assert release.wait(60)
        return real(*args, **kwargs)

    monkeypatch.setattr(demos, "_process", paused)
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


def test_strokes_waiting_for_the_pool_hold_no_worker_thread(tmp_path, strokes):
    """The endpoint is async: a stroke waits for the processing pool on the event loop. Six
    strokes queue behind a task that holds the pool's one process; while they wait, the
    request thread pool lends no thread (each held one when the route was a sync function)."""
    import multiprocessing

    import anyio

    _, app, pid, token = _app_with_participant(tmp_path, processes=1)
    manager = multiprocessing.Manager()
    gate = manager.Event()
    pool = demos._pool_for(1)
    blocker = pool.submit(gate.wait, 120)  # the pool's process is busy until the gate opens
    waiting = 6
    answers: list = []
    try:
        with TestClient(app) as client:
            def send(k: int) -> None:
                answers.append(client.post(
                    f"{API}/participants/{pid}/demonstrations",
                    json=strokes[k % len(strokes)].model_dump(),
                    headers={"Authorization": f"Bearer {token}"}))
            senders = [threading.Thread(target=send, args=(k,)) for k in range(waiting)]
            for t in senders:
                t.start()
            deadline = threading.Event()
            for _ in range(600):  # the six strokes reach the pool's queue
                if len(pool._pending_work_items) == 1 + waiting:
                    break
                deadline.wait(0.1)
            assert len(pool._pending_work_items) == 1 + waiting
            borrowed = client.portal.call(
                lambda: anyio.to_thread.current_default_thread_limiter().borrowed_tokens)
            gate.set()
            for t in senders:
                t.join(120)
        assert borrowed == 0, f"{borrowed} request thread(s) held by strokes waiting for the pool"
        assert blocker.result(60) is True
        assert sorted(a.status_code for a in answers) == [201] * waiting, \
            [a.text for a in answers if a.status_code != 201]
    finally:
        gate.set()
        manager.shutdown()
        demos.shutdown_pool()


def test_a_request_looks_its_token_up_once(tmp_path, strokes, monkeypatch):
    """The guard (requests with a body), study access and the principal share one answer: one
    token lookup per request, where a stroke made three (plus the participant row by key). A
    participant's token is one query (with the study's invite lifetime), and the guard's row is
    taken into the route's session without another."""
    from sqlalchemy import event

    from server.services import accounts

    settings, app, pid, token = _app_with_participant(tmp_path, processes=0)
    client = TestClient(app)
    calls: list[str] = []
    real = accounts.principal_for_token

    def counted(*args, **kwargs):
        calls.append("principal_for_token")
        return real(*args, **kwargs)
    monkeypatch.setattr(accounts, "principal_for_token", counted)
    statements: list[str] = []

    def seen(_conn, _cursor, statement, *_args):
        statements.append(" ".join(statement.split()).lower())
    event.listen(get_engine(settings.db_url), "before_cursor_execute", seen)

    def reads_of(table: str) -> int:
        return sum(1 for st in statements if st.startswith("select") and f"from {table} " in st)

    headers = {"Authorization": f"Bearer {token}"}
    r = client.post(f"{API}/participants/{pid}/demonstrations", json=strokes[0].model_dump(),
                    headers=headers)
    assert r.status_code == 201, r.text
    assert calls == ["principal_for_token"], calls
    # the token's one query; no experimenter miss, no load of the participant by key
    assert reads_of("participant") == 1 and reads_of("api_token") == 0, statements
    assert not any("from invite_lifetime " in st and "from participant " not in st
                   for st in statements), statements
    calls.clear()
    statements.clear()
    r = client.get(f"{API}/participants/{pid}/demonstrations", headers=headers)  # no body
    assert r.status_code == 200 and len(r.json()) == 1
    assert calls == ["principal_for_token"], calls
    assert reads_of("api_token") == 0, statements
    calls.clear()
    statements.clear()
    r = client.get(f"{API}/participants/{pid}/demonstrations",
                   headers={"Authorization": "Bearer not-a-token"})
    assert r.status_code == 401 and calls == ["principal_for_token"]
    # an unknown token misses both kinds: one query each
    assert reads_of("participant") == 1 and reads_of("api_token") == 0, statements
    assert sum(1 for st in statements if "join api_token" in st) == 1, statements
    event.remove(get_engine(settings.db_url), "before_cursor_execute", seen)
    client.close()


@pytest.mark.parametrize("with_session", [False, True])
def test_a_participant_withdrawn_while_their_stroke_is_processed_gets_a_404(
        tmp_path, strokes, monkeypatch, with_session):
    """The participant is withdrawn (every row deleted) while their stroke is in processing:
    the answer is a 404 that says so, and nothing of the stroke is stored (it was a 500, the
    insert's foreign key failing)."""
    from sqlalchemy import func, select

    from server.models import AuditEvent, Demonstration
    from server.services.participants import withdraw

    settings, app, pid, token = _app_with_participant(tmp_path, processes=0)
    client = TestClient(app)
    headers = {"Authorization": f"Bearer {token}"}
    query = ""
    if with_session:
        session = client.post(f"{API}/participants/{pid}/sessions",
                              json={"kind": "demonstration"}, headers=headers)
        assert session.status_code == 201, session.text
        query = f"?session_id={session.json()['id']}"
    started, release = threading.Event(), threading.Event()
    real = demos._process

    def paused(*args, **kwargs):
        started.set()
        assert release.wait(60)
        return real(*args, **kwargs)

    monkeypatch.setattr(demos, "_process", paused)
    answers = []
    sender = threading.Thread(target=lambda: answers.append(client.post(
        f"{API}/participants/{pid}/demonstrations{query}", json=strokes[0].model_dump(),
        headers=headers)))
    sender.start()
    try:
        assert started.wait(60), "the stroke never reached its processing"
        with session_scope(settings.db_url) as db:
            withdraw(db, participant_id=pid, settings=settings, actor="experimenter:1")
    finally:
        release.set()
        sender.join(60)
    assert answers, "no answer"
    r = answers[0]
    assert r.status_code == 404, r.text
    assert r.json()["detail"] == (f"participant {pid} no longer exists (withdrawn while the "
                                  "stroke was processed); nothing was stored")
    with session_scope(settings.db_url) as db:
        assert db.scalar(select(func.count()).select_from(Demonstration)) == 0
        assert db.scalar(select(func.count()).select_from(AuditEvent).where(
            AuditEvent.action == "demonstration.create")) == 0
    client.close()
