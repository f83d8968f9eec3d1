"""Withdrawal leaves no trace but the documented ones (issue 19 item 5).

What may remain after a withdrawal (``server.services.participants.withdraw``): one
``withdrawal`` row (participant row id, study id, code hash), its journal line, and one audit
event ``participant.withdraw`` that names the withdrawal row. These tests look at every table,
the SQLite files on disk (database and write-ahead log) and the data directory.
"""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from sqlalchemy import inspect, select, text

from server.db import get_engine, session_scope
from server.models import AuditEvent, Participant
from server.models.withdrawal import Withdrawal
from server.security import token_hash
from server.services.participants import code_hash

API = "/api/v1"
CODE = "Kestrel-9431"
DEMOGRAPHICS = {"age_band": "35-44", "gender": "nonbinary-xq"}


# the tests of the SQLite files on disk run on the SQLite server only
sqlite_only = pytest.mark.parametrize("server", ["sqlite"], indirect=True)


def _withdraw_one(server):
    study = server.study("traces")
    gone = server.participant(study["id"], CODE)
    stays = server.participant(study["id"], "Heron-17")
    server.client.post(f"{API}/participants/{gone.id}/consent", headers=gone.headers)
    ids = server.populate(gone)
    server.populate(stays)
    with session_scope(server.settings.db_url) as db:
        db.get(Participant, gone.id).demographics = DEMOGRAPHICS
    stroke_text = json.dumps(server.strokes[0].model_dump()["points"][3])
    r = server.client.delete(f"{API}/participants/{gone.id}", headers=server.exp)
    assert r.status_code == 204, r.text
    secrets = {"code": CODE, "token": gone.token, "token hash": token_hash(gone.token),
               "demographics": DEMOGRAPHICS["gender"]}
    return server, study["id"], gone, stays, ids, secrets, stroke_text


@pytest.fixture
def withdrawn(server):
    """A participant with one of everything (and demographics), withdrawn; one who stays (on
    each database)."""
    return _withdraw_one(server)


def _db_path(server) -> Path:
    return Path(server.settings.db_url.removeprefix("sqlite:///"))


def test_no_audit_event_keeps_the_participant_id(withdrawn) -> None:
    server, study_id, gone, stays, ids, _, _ = withdrawn
    with session_scope(server.settings.db_url) as db:
        events = db.scalars(select(AuditEvent)).all()
        record = db.scalar(select(Withdrawal))
    about_gone = [(e.actor, e.action, e.record_type, e.record_id) for e in events
                  if e.actor == f"participant:{gone.id}"
                  or (e.record_type, e.record_id) in {
                      ("participant", gone.id), ("demonstration", ids["demo"]),
                      ("training_job", ids["job"]), ("policy", ids["policy"])}]
    assert about_gone == []
    withdraw_events = [e for e in events if e.action == "participant.withdraw"]
    assert len(withdraw_events) == 1
    ev = withdraw_events[0]
    assert (ev.record_type, ev.record_id) == ("withdrawal", record.id)
    assert ev.detail == {"study_id": study_id, "jobs": 1}
    # the one who stays keeps their whole trail (their demo's and their own events)
    assert any(e.actor == f"participant:{stays.id}" for e in events)
    assert any(e.record_type == "participant" and e.record_id == stays.id for e in events)


@sqlite_only
def test_the_sqlite_files_hold_no_trace(server) -> None:
    """Right after the withdrawal the WAL is empty, and neither file holds the code, the
    token hash, the demographics or a point of the stroke (secure_delete overwrote them)."""
    server, *_, secrets, stroke_text = _withdraw_one(server)
    db_path = _db_path(server)
    wal = db_path.with_name(db_path.name + "-wal")
    assert not wal.exists() or wal.stat().st_size == 0
    # the other participant's identical stroke is still stored: only the code etc. must go
    raw = db_path.read_bytes() + (wal.read_bytes() if wal.exists() else b"")
    for what, secret in secrets.items():
        assert secret.encode() not in raw, f"the {what} is still in the database files"
    assert stroke_text.encode() in raw  # sanity: the search does find stored rows


@sqlite_only
def test_secure_delete_is_set_by_the_connection_setup(server) -> None:
    with get_engine(server.settings.db_url).connect() as conn:
        assert conn.exec_driver_sql("PRAGMA secure_delete").scalar() == 1
        assert conn.exec_driver_sql("PRAGMA journal_mode").scalar() == "wal"


def test_nothing_else_remains(withdrawn) -> None:
    """Every row of every table, and every file of the data directory: the participant's id
    appears only in the withdrawal row, and no secret appears anywhere."""
    server, study_id, gone, *_, secrets, _ = withdrawn
    mentions = []
    with get_engine(server.settings.db_url).connect() as conn:
        for t in inspect(conn).get_table_names():
            result = conn.execute(text(f'SELECT * FROM "{t}"'))
            cols = list(result.keys())
            for row in result:
                dumped = json.dumps([str(v) for v in row])
                assert not any(s in dumped for s in secrets.values()), (t, row)
                if "participant_id" in cols and row[cols.index("participant_id")] == gone.id:
                    mentions.append(t)
                if t == "withdrawal" and row[cols.index("withdrawn_participant_id")] == gone.id:
                    mentions.append(t)
                if t == "audit_event" and f"participant:{gone.id}" in dumped:
                    mentions.append(t)
        withdrawal = conn.execute(text(
            "SELECT withdrawn_participant_id, study_id, code_hash FROM withdrawal")).all()
    assert mentions == ["withdrawal"]
    assert [tuple(r) for r in withdrawal] == [(gone.id, study_id, code_hash(study_id, CODE))]
    journal = (server.settings.data_dir / "withdrawals.jsonl").read_text().splitlines()
    assert [json.loads(line) for line in journal] == [
        {"participant_id": gone.id, "study_id": study_id,
         "code_hash": code_hash(study_id, CODE)}]
    for f in server.settings.data_dir.rglob("*"):
        if f.is_file():
            data = f.read_bytes()
            for what, secret in secrets.items():
                assert secret.encode() not in data, f"the {what} is in {f}"


def test_a_withdrawn_code_is_never_given_again(withdrawn) -> None:
    server, study_id, *_ = withdrawn
    c = server.client
    again = c.post(f"{API}/studies/{study_id}/participants", json={"code": CODE},
                   headers=server.exp)
    assert again.status_code == 409
    assert "withdrawn" in again.json()["detail"]
    # another study's code space is its own
    other = server.study("other")
    assert c.post(f"{API}/studies/{other['id']}/participants", json={"code": CODE},
                  headers=server.exp).status_code == 201
    # a generated code skips an explicitly chosen code that was withdrawn
    s = server.study("generated")
    p1 = server.participant(s["id"], "P01")
    assert c.delete(f"{API}/participants/{p1.id}", headers=server.exp).status_code == 204
    assert server.participant(s["id"]).code == "P02"
