"""Withdrawal: every row and file of the participant goes, the others' stay, one clean audit."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from sqlalchemy import func, select

from server.db import session_scope
from server.models import AuditEvent, Base, EpochMetric, Participant, Policy, TrainingJob
from server.models.withdrawal import Withdrawal
from server.services.training import job_dir

API = "/api/v1"
DEMOGRAPHICS = {"age_band": "35-44", "gender": "nonbinary-xq", "handedness": "left-zz"}


@pytest.fixture
def two(server):
    """Two participants of one study, each with a consent, a session, a demo, survey answers,
    a training job with epoch metrics and a policy with files; the first has demographics."""
    study = server.study("withdrawal")
    gone = server.participant(study["id"], "Kestrel-42")
    stays = server.participant(study["id"], "Heron-17")
    ids = {}
    for p in (gone, stays):
        server.client.post(f"{API}/participants/{p.id}/consent", headers=p.headers)
        ids[p.code] = server.populate(p)
    with session_scope(server.settings.db_url) as db:
        db.get(Participant, gone.id).demographics = DEMOGRAPHICS
    return server, study["id"], gone, stays, ids


def participant_tables() -> list:
    return [t for t in Base.metadata.sorted_tables if "participant_id" in t.c]


def rows_of(server, participant_id: int) -> dict[str, int]:
    with session_scope(server.settings.db_url) as db:
        return {t.name: db.scalar(select(func.count()).select_from(t).where(
            t.c.participant_id == participant_id)) for t in participant_tables()}


def policy_dir(server, policy_id: int) -> Path:
    with session_scope(server.settings.db_url) as db:
        return server.settings.data_dir / db.get(Policy, policy_id).directory


def files_under(d: Path) -> dict[str, bytes]:
    return {str(p.relative_to(d)): p.read_bytes() for p in sorted(d.rglob("*")) if p.is_file()}


def test_withdrawal_deletes_everything_of_the_participant_only(two) -> None:
    server, study_id, gone, stays, ids = two
    tables = participant_tables()
    assert {t.name for t in tables} >= {"study_session", "demonstration", "training_job",
                                        "policy", "survey_response"}
    seeded = {"study_session", "demonstration", "training_job", "policy", "survey_response"}
    assert all(n > 0 for t, n in rows_of(server, gone.id).items() if t in seeded)
    stays_rows = rows_of(server, stays.id)
    assert all(n > 0 for t, n in stays_rows.items() if t in seeded)
    gone_dir, stays_dir = (policy_dir(server, ids[p.code]["policy"]) for p in (gone, stays))
    assert files_under(gone_dir) and gone_dir != stays_dir
    stays_files = files_under(stays_dir)
    # a second job of the participant, without a policy but with a checkpoint in its dir
    extra = server.job(gone, overrides={"epochs": 2})
    extra_dir = job_dir(server.settings, extra["id"])
    extra_dir.mkdir(parents=True)
    (extra_dir / "checkpoint.pt").write_bytes(b"ckpt")
    server.add_metrics(extra["id"], 1)
    gone_jobs = [ids[gone.code]["job"], extra["id"]]
    with session_scope(server.settings.db_url) as db:
        assert db.scalar(select(func.count()).select_from(EpochMetric).where(
            EpochMetric.job_id.in_(gone_jobs))) == 4
    stays_metrics = server.client.get(f"{API}/training-jobs/{ids[stays.code]['job']}/metrics",
                                      headers=server.exp).json()

    r = server.client.delete(f"{API}/participants/{gone.id}", headers=server.exp)
    assert r.status_code == 204
    assert r.content == b""

    # no row of the participant in any table with a participant_id, nor the participant
    assert rows_of(server, gone.id) == {t.name: 0 for t in tables}
    with session_scope(server.settings.db_url) as db:
        assert db.get(Participant, gone.id) is None
        assert db.scalar(select(func.count()).select_from(EpochMetric).where(
            EpochMetric.job_id.in_(gone_jobs))) == 0
        assert db.scalar(select(func.count()).select_from(TrainingJob).where(
            TrainingJob.id.in_(gone_jobs))) == 0
    assert not gone_dir.exists() and not extra_dir.exists()

    # the other participant is intact: rows, files, metrics, API access
    assert rows_of(server, stays.id) == stays_rows
    assert files_under(stays_dir) == stays_files
    c = server.client
    assert c.get(f"{API}/participants/{stays.id}", headers=stays.headers).status_code == 200
    assert c.get(f"{API}/training-jobs/{ids[stays.code]['job']}/metrics",
                 headers=stays.headers).json() == stays_metrics
    assert c.get(f"{API}/policies/{ids[stays.code]['policy']}/files/onnx",
                 headers=stays.headers).status_code == 200
    listed = c.get(f"{API}/studies/{study_id}/participants", headers=server.exp).json()
    assert [p["code"] for p in listed] == [stays.code]


def test_withdrawn_invite_token_is_401(two) -> None:
    server, _, gone, _, ids = two
    assert server.client.delete(f"{API}/participants/{gone.id}",
                                headers=server.exp).status_code == 204
    for path in (f"/participants/{gone.id}", f"/participants/{gone.id}/demonstrations",
                 f"/training-jobs/{ids[gone.code]['job']}",
                 f"/policies/{ids[gone.code]['policy']}"):
        r = server.client.get(API + path, headers=gone.headers)
        assert r.status_code == 401, (path, r.text)
    r = server.client.post(f"{API}/participants/{gone.id}/demonstrations",
                           json=server.strokes[0].model_dump(), headers=gone.headers)
    assert r.status_code == 401


def test_withdrawal_leaves_one_audit_event_without_personal_data(two) -> None:
    server, _, gone, stays, _ = two
    assert server.client.delete(f"{API}/participants/{gone.id}",
                                headers=server.exp).status_code == 204
    with session_scope(server.settings.db_url) as db:
        events = db.scalars(select(AuditEvent).where(
            AuditEvent.action == "participant.withdraw")).all()
        assert len(events) == 1
        ev = events[0]
        # the event names the withdrawal record, not the participant (issue 19 item 5)
        assert ev.record_type == "withdrawal"
        assert db.get(Withdrawal, ev.record_id).withdrawn_participant_id == gone.id
        assert ev.actor.startswith("experimenter:")
        assert set(ev.detail) <= {"study_id", "jobs"}
        everything = json.dumps([
            [ev.actor, ev.action, ev.record_type, ev.record_id, ev.detail]
            for ev in db.scalars(select(AuditEvent))])
    secrets = [gone.code, gone.token, stays.code, stays.token, *DEMOGRAPHICS.values()]
    for secret in secrets:
        assert secret not in everything, f"{secret!r} is in the audit log"


def test_withdrawing_again_or_an_unknown_participant_is_404(two) -> None:
    server, _, gone, stays, _ = two
    c = server.client
    assert c.delete(f"{API}/participants/{gone.id}", headers=server.exp).status_code == 204
    again = c.delete(f"{API}/participants/{gone.id}", headers=server.exp)
    assert again.status_code == 404
    assert again.json() == {"detail": f"participant {gone.id} not found"}
    assert c.delete(f"{API}/participants/424242", headers=server.exp).status_code == 404
    assert c.get(f"{API}/participants/{gone.id}", headers=server.exp).status_code == 404
    with session_scope(server.settings.db_url) as db:
        assert db.scalar(select(func.count()).select_from(AuditEvent).where(
            AuditEvent.action == "participant.withdraw")) == 1
    assert c.get(f"{API}/participants/{stays.id}", headers=stays.headers).status_code == 200


def test_withdrawal_removes_answers_from_the_export(two) -> None:
    server, study_id, gone, stays, _ = two
    url = f"{API}/studies/{study_id}/export/surveys"
    before = server.client.get(url, params={"format": "json"}, headers=server.exp).json()
    assert {r["participant"] for r in before["rows"]} == {gone.code, stays.code}
    server.client.delete(f"{API}/participants/{gone.id}", headers=server.exp)
    after = server.client.get(url, params={"format": "json"}, headers=server.exp).json()
    assert {r["participant"] for r in after["rows"]} == {stays.code}
    assert gone.code not in server.client.get(url, headers=server.exp).text


def test_withdrawn_code_is_not_reused(tmp_path) -> None:
    """An older export's P02 must never become a different person."""
    from server.db import session_scope
    from server.migrate import upgrade
    from server.services import participants, studies
    from server.settings import Settings

    settings = Settings(data_dir=tmp_path)
    upgrade(settings.db_url)
    with session_scope(settings.db_url) as db:
        study = studies.create_study(db, name="codes", actor="test")
        participants.create_participant(db, study_id=study.id, actor="test")
        p2, _ = participants.create_participant(db, study_id=study.id, actor="test")
        assert p2.code == "P02"
        participants.withdraw(db, participant_id=p2.id, settings=settings, actor="test")
        p3, _ = participants.create_participant(db, study_id=study.id, actor="test")
        assert p3.code == "P03"
