"""The sample study of `make run` (`serve --sample`): personas with demonstrations, a login
file only its owner can read, fresh links on every run."""

from __future__ import annotations

import json
import stat

from fastapi.testclient import TestClient
from sqlalchemy import func, select

from server.app import create_app
from server.db import session_scope
from server.migrate import upgrade
from server.models import Demonstration, Participant, Study
from server.sample import SAMPLE_STUDY, seed_sample, write_login
from server.settings import Settings


def test_sample_study_has_both_personas_with_demos_and_a_private_login(tmp_path) -> None:
    settings = Settings(data_dir=tmp_path / "data", database_url=None, redis_url=None)
    upgrade(settings.db_url)
    first = seed_sample(settings)
    with session_scope(settings.db_url) as db:
        study = db.scalar(select(Study).where(Study.name == SAMPLE_STUDY))
        assert study is not None and study.id == first["study_id"]
        people = db.scalars(select(Participant).where(Participant.study_id == study.id)).all()
        assert sorted(p.code for p in people) == ["P01", "P02"]
        for p in people:
            layouts = dict(db.execute(
                select(Demonstration.layout, func.count()).where(
                    Demonstration.participant_id == p.id, Demonstration.kept.is_(True))
                .group_by(Demonstration.layout)).all())
            assert set(layouts) == {"corridor", "room"} and min(layouts.values()) >= 4
    assert [p["persona"] for p in first["participants"]] == ["front-curve", "wall-follow"]

    path = write_login(settings, first)
    assert stat.S_IMODE(path.stat().st_mode) == 0o600
    login = json.loads(path.read_text())
    with TestClient(create_app(settings)) as client:
        r = client.post("/api/v1/auth/login", json=login)
        assert r.status_code == 200, r.text
        again = seed_sample(settings)  # same study, new password and new invite links
        assert again["study_id"] == first["study_id"]
        assert client.post("/api/v1/auth/login", json=login).status_code == 401
        old = first["participants"][0]["invite_url"].rsplit("/p/", 1)[1]
        new = again["participants"][0]["invite_url"].rsplit("/p/", 1)[1]
        pid = first["participants"][0]["id"]
        headers = {"Authorization": f"Bearer {old}"}
        assert client.get(f"/api/v1/participants/{pid}", headers=headers).status_code == 401
        headers = {"Authorization": f"Bearer {new}"}
        assert client.get(f"/api/v1/participants/{pid}", headers=headers).status_code == 200
    with session_scope(settings.db_url) as db:
        # run twice, still one sample study (beside it, the fresh participant's try-out study)
        assert db.scalar(select(func.count()).select_from(Study).where(
            Study.name == SAMPLE_STUDY)) == 1
