"""``navstudy db backup`` and ``navstudy db restore`` (issue 19 item 9), run as commands.

A backup taken while demos and answers are being written holds every one acknowledged before
it began, each as it was; a restore applies again every withdrawal recorded after the backup.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import threading
from pathlib import Path

import pytest
from sqlalchemy import select

from server.db import session_scope
from server.models import Demonstration, Participant, SurveyResponse
from server.models.withdrawal import Withdrawal
from server.services import demos, participants, studies, surveys

API = "/api/v1"
ANSWERS = {"comfortable_interaction": 4, "intuitive_drawing": 5, "liked_environments": 3}


def navstudy(settings, *args: str) -> dict:
    env = {**os.environ, "NAVSTUDY_DATA_DIR": str(settings.data_dir)}
    env.pop("NAVSTUDY_DATABASE_URL", None)
    if settings.database_url:
        env["NAVSTUDY_DATABASE_URL"] = settings.database_url
    r = subprocess.run([sys.executable, "-m", "server.cli", "db", *args, "--json"], env=env,
                       capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr[-2000:]
    return json.loads(r.stdout)


def _content(url: str) -> tuple[dict, dict]:
    with session_scope(url) as db:
        d = {r.id: (r.participant_id, r.stroke, r.transitions) for r in
             db.scalars(select(Demonstration))}
        s = {r.id: (r.participant_id, r.item, r.score) for r in
             db.scalars(select(SurveyResponse))}
    return d, s


@pytest.mark.parametrize("server", ["sqlite"], indirect=True)
def test_a_backup_taken_during_writes_holds_every_acknowledged_write(server, tmp_path,
                                                                     strokes) -> None:
    from server.settings import Settings

    url = server.settings.db_url
    with session_scope(url) as db:
        study = studies.create_study(db, name="backup", actor="test")
        people = [participants.create_participant(db, study_id=study.id, actor="test")[0].id
                  for _ in range(3)]
    acked: list[tuple[str, int, float]] = []  # (kind, id, when acknowledged)
    lock, stop, enough = threading.Lock(), threading.Event(), threading.Event()
    clock = threading.Lock()
    order = [0]

    def tick() -> int:
        with clock:
            order[0] += 1
            return order[0]

    def demo_writer(pid: int) -> None:
        k = 0
        while not stop.is_set():
            with session_scope(url) as db:
                row = demos.submit_demo(db, participant=db.get(Participant, pid),
                                        stroke=strokes[k % len(strokes)], processes=0)
                with lock:
                    acked.append(("demo", row.id, tick()))
            k += 1

    def survey_writer(pid: int) -> None:
        while not stop.is_set():
            with session_scope(url) as db:
                rows = surveys.submit_answers(db, participant=db.get(Participant, pid),
                                              questionnaire="demo_interface", answers=ANSWERS)
                with lock:
                    acked.extend(("answer", r.id, tick()) for r in rows)
                    if sum(1 for a in acked if a[0] == "demo") >= 2:
                        enough.set()

    threads = [threading.Thread(target=demo_writer, args=(people[0],)),
               threading.Thread(target=survey_writer, args=(people[1],)),
               threading.Thread(target=survey_writer, args=(people[2],))]
    for t in threads:
        t.start()
    try:
        assert enough.wait(timeout=240), "the writers wrote nothing"
        began = tick()
        backup = tmp_path / "backups" / "navstudy.db"
        out = navstudy(server.settings, "backup", str(backup))
        ended = tick()
    finally:
        stop.set()
        for t in threads:
            t.join()
    assert out["kind"] == "sqlite" and backup.stat().st_size == out["bytes"]
    writes_during = [a for a in acked if began < a[2] < ended]
    assert writes_during, "no write happened while the backup ran"

    # restored on a new machine: an empty data dir
    fresh = Settings(data_dir=tmp_path / "restored")
    got = navstudy(fresh, "restore", str(backup), "--yes")
    assert got["withdrawals_reapplied"] == 0
    live_demos, live_answers = _content(url)
    new_demos, new_answers = _content(fresh.db_url)
    before = {(k, i) for k, i, when in acked if when < began}
    restored = {("demo", i) for i in new_demos} | {("answer", i) for i in new_answers}
    assert before <= restored, f"acknowledged before the backup, missing: {before - restored}"
    assert restored <= {(k, i) for k, i, _ in acked}  # nothing that was never acknowledged
    for i, row in new_demos.items():
        assert row == live_demos[i]  # stroke and transitions byte for byte
    for i, row in new_answers.items():
        assert row == live_answers[i]
    # answers are one transaction per questionnaire: never half of one
    per_submission: dict[int, int] = {}
    with session_scope(fresh.db_url) as db:
        for r in db.scalars(select(SurveyResponse)):
            per_submission[r.participant_id] = per_submission.get(r.participant_id, 0) + 1
    assert all(n % len(ANSWERS) == 0 for n in per_submission.values())


def test_a_restore_applies_later_withdrawals_again(server, tmp_path) -> None:
    """Backup with two participants; one withdraws afterwards; the restore (into the same
    database, and after the database file itself was lost) does not bring them back."""
    s = server.study("restore")
    gone, stays = server.participant(s["id"], "Wren-5"), server.participant(s["id"])
    gone_ids, stays_ids = server.populate(gone), server.populate(stays)
    backup = tmp_path / "navstudy.backup"
    assert navstudy(server.settings, "backup", str(backup))["bytes"] > 0
    r = server.client.delete(f"{API}/participants/{gone.id}", headers=server.exp)
    assert r.status_code == 204
    server.client.close()
    from server.db import get_engine, session_factory

    get_engine(server.settings.db_url).dispose()
    out = navstudy(server.settings, "restore", str(backup), "--yes")
    assert out["withdrawals_reapplied"] == 1

    def check() -> None:
        with session_scope(server.settings.db_url) as db:
            assert db.get(Participant, gone.id) is None
            assert db.get(Demonstration, gone_ids["demo"]) is None
            assert db.get(Participant, stays.id) is not None
            assert db.get(Demonstration, stays_ids["demo"]) is not None
            w = db.scalars(select(Withdrawal)).all()
            assert [x.withdrawn_participant_id for x in w] == [gone.id]
            with pytest.raises(Exception, match="withdrawn"):
                participants.create_participant(db, study_id=s["id"], code="Wren-5",
                                                actor="test")
    check()

    if server.settings.database_url is None:  # SQLite: the database file itself is lost
        db_file = Path(server.settings.db_url.removeprefix("sqlite:///"))
        get_engine(server.settings.db_url).dispose()
        for f in db_file.parent.glob(db_file.name + "*"):
            f.unlink()
        out = navstudy(server.settings, "restore", str(backup), "--yes")
        assert out["withdrawals_reapplied"] == 1  # from the journal beside it
        # a new file: this process's engine refuses it (it watches the old inode), as a
        # running server would; a restarted one opens it
        get_engine.cache_clear()
        session_factory.cache_clear()
        check()


def test_restore_needs_yes_and_a_sound_backup(tmp_path) -> None:
    from server.settings import Settings

    settings = Settings(data_dir=tmp_path / "d")
    env = {**os.environ, "NAVSTUDY_DATA_DIR": str(settings.data_dir)}
    env.pop("NAVSTUDY_DATABASE_URL", None)
    junk = tmp_path / "junk.db"
    junk.write_bytes(b"not a database at all" * 100)
    for args, words in ((["restore", str(junk)], "--yes"),
                        (["restore", str(junk), "--yes"], "not"),
                        (["restore", str(tmp_path / "none.db"), "--yes"], "no backup file")):
        r = subprocess.run([sys.executable, "-m", "server.cli", "db", *args], env=env,
                           capture_output=True, text=True, timeout=300)
        assert r.returncode != 0 and words in r.stderr, (args, r.stderr[-500:])
