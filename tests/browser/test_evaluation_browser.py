"""The evaluation session in a real browser against a real ``navstudy serve`` process.

A participant with two real (tiny) trained policies, one per layout, watches all 24 stored
episodes at ``playback_speed`` 20 and answers the three Q1-Q3 surveys and the final
questionnaire, to the thank-you screen. In the middle of condition 2 the page is reloaded (it
resumes at the same episode), then the server is killed with SIGKILL and started again: every
answer committed before is still there, and the session goes on at the same episode. Every
websocket frame the participant's browser received is decoded (viser: zstd msgpack) and, with
every page text seen, checked for an approach's name.

Screenshots go to ``tests/browser/artifacts/`` (git-ignored).
"""

from __future__ import annotations

import re
import time

import msgspec
import pytest
import zstandard

from server.db import session_scope
from server.migrate import upgrade
from server.models import Participant, SurveyResponse
from server.models.evaluation import Evaluation, EvaluationRating
from server.scene.screens import likert_labels
from server.services import evaluation, participants, studies
from server.settings import Settings
from study.questionnaires import ANCHORS
from tests.browser.conftest import open_scene, shot, wait_for
from tests.fixtures.evaluation_policies import install
from tests.server._procs import Proc, free_port

# an approach's name as a word or a part of an identifier (own_policy, social_cost, dwa_...),
# not inside a random id such as viser's node and GUI ids (letters and digits on both sides)
FORBIDDEN = re.compile(r"(?i)(?<![a-z0-9])(dwa|social|own_policy|ours|polic(y|ies)|planners?|"
                       r"sc)(?![a-z0-9])")
ANSWERS = [(4, 2, 5), (3, 3, 3), (5, 1, 4)]  # Q1-Q3 per condition, in the order watched
FINAL = (5, 4, 2)


def strings(obj, out: list[str]) -> list[str]:
    """Every string (keys and values) of a decoded message."""
    if isinstance(obj, str):
        out.append(obj)
    elif isinstance(obj, dict):
        for k, v in obj.items():
            strings(k, out)
            strings(v, out)
    elif isinstance(obj, list | tuple):
        for v in obj:
            strings(v, out)
    return out


def frame_strings(payload: bytes | str) -> list[str]:
    """The strings of one viser websocket frame: [8 B size][8 B compressed size][zstd msgpack]."""
    if isinstance(payload, str):
        return [payload]
    size = int.from_bytes(payload[0:8], "little")
    csize = int.from_bytes(payload[8:16], "little")
    inner = zstandard.ZstdDecompressor().decompress(payload[16:16 + csize], max_output_size=size)
    return strings(msgspec.msgpack.decode(inner), [])


class Serve:
    """``navstudy serve`` on fixed ports (a restart keeps the invite link working)."""

    def __init__(self, data_dir) -> None:
        self.data_dir, self.port, self.scene_port = data_dir, free_port(), free_port()
        self.proc: Proc | None = None

    def start(self) -> Serve:
        import httpx

        self.proc = Proc("serve", ["serve", "--port", str(self.port), "--scene-port",
                                   str(self.scene_port), "--workers", "0"], self.data_dir)

        def up() -> bool:
            try:
                return httpx.get(f"http://127.0.0.1:{self.scene_port}/", timeout=2).is_success
            except httpx.HTTPError:
                return False

        from tests.server._procs import wait_for as wait_proc

        wait_proc(up, timeout=300, what="the scene", procs=[self.proc])
        return self

    def kill9(self) -> None:
        self.proc.kill9()

    def stop(self) -> None:
        if self.proc is not None:
            self.proc.stop()


@pytest.fixture
def prepared(tmp_path):
    """A consented participant whose evaluation is prepared (episodes computed by the queue
    task's body, here in the test process) and opened at playback speed 20."""
    data_dir = tmp_path / "data"
    data_dir.mkdir()
    settings = Settings(data_dir=data_dir, database_url=None, redis_url=None)
    upgrade(settings.db_url)
    with session_scope(settings.db_url) as db:
        study = studies.create_study(db, name="evaluation browser", actor="test")
        p, token = participants.create_participant(db, study_id=study.id, actor="test")
        participants.record_consent(db, participant=p)
        pid = p.id
    install(settings, pid, preset="paper")
    with session_scope(settings.db_url) as db:
        ev = evaluation.prepare(db, settings, participant=db.get(Participant, pid),
                                playback_speed=20.0, actor="test")
        ev_id = ev.id
    assert evaluation.compute_episodes(settings, ev_id) == "ready"
    with session_scope(settings.db_url) as db:
        evaluation.open_evaluation(db, participant=db.get(Participant, pid), actor="test")
    return settings, pid, token


def cursor(settings: Settings, pid: int) -> int:
    with session_scope(settings.db_url) as db:
        return db.query(Evaluation).filter_by(participant_id=pid).one().cursor


def test_a_whole_blinded_evaluation_session_with_reload_and_kill(prepared, browser) -> None:
    settings, pid, token = prepared
    srv = Serve(settings.data_dir).start()
    url = (f"http://127.0.0.1:{srv.scene_port}/?websocket=ws://127.0.0.1:{srv.scene_port}"
           f"/p/{token}")
    frames: list = []
    texts: list[str] = []
    ctx = browser.new_context(viewport={"width": 1024, "height": 640})
    try:
        page = ctx.new_page()
        page.on("websocket", lambda ws: ws.on("framereceived", frames.append))
        started = time.monotonic()
        open_scene(page, url, button="Start")
        # the invite token leaves the address bar: the tab holds a session key instead
        wait_for(lambda: "websocket=" not in page.url, what="the link gone from the address bar")
        assert token not in page.url and token not in page.inner_text("body")
        saved = page.evaluate("sessionStorage.getItem('navstudy-ws')")
        assert "/s/" in saved and token not in saved
        shot(page, "eval_01_intro")
        texts.append(page.inner_text("body"))
        page.get_by_role("button", name="Start").click()
        at = 0

        def watch_episode(at: int) -> None:
            nxt = page.get_by_role("button", name="Next")
            deadline = time.monotonic() + 90
            while cursor(settings, pid) != at + 1:
                # A click can land on the previous episode's button while the browser still
                # shows it enabled (its disabling is on the way): the scene ignores that click
                # (the step is not being watched), so wait for the new one and press again.
                assert time.monotonic() < deadline, f"step {at} not committed within 90 s"
                wait_for(nxt.is_enabled, 60, what=f"the end of episode step {at}")
                if cursor(settings, pid) == at + 1:
                    break  # the earlier click was committed meanwhile
                texts.append(page.inner_text("body"))
                nxt.click()
                try:
                    wait_for(lambda: cursor(settings, pid) == at + 1, 10,
                             what=f"step {at} committed")
                except AssertionError:
                    continue

        def survey(at: int, scores: tuple[int, ...], done_text: str) -> None:
            submit = page.get_by_role("button", name="Submit answers")
            submit.wait_for(timeout=30_000)
            texts.append(page.inner_text("body"))
            names = likert_labels(ANCHORS)  # the anchor words on the buttons
            for i, score in enumerate(scores):
                page.get_by_role("button", name=names[score - 1], exact=True).nth(i).click()
                page.get_by_text(f"Your answer: {score}").first.wait_for(timeout=15_000)
            wait_for(submit.is_enabled, what="the submit button")
            submit.click()
            wait_for(lambda: cursor(settings, pid) == at + 1, 30, what=f"survey {at} committed")
            page.get_by_text(done_text).first.wait_for(timeout=30_000)

        page.get_by_text("situation 1 of 8").first.wait_for(timeout=30_000)
        shot(page, "eval_02_eye_view")
        page.get_by_role("button", name="Look left").click()
        page.get_by_role("button", name="Overview").click()
        for _ in range(8):
            watch_episode(at)
            at += 1
        survey(at, ANSWERS[0], "situation 1 of 8")
        at += 1
        for _ in range(2):  # into condition 2: its third episode is on screen
            watch_episode(at)
            at += 1
        page.get_by_text("situation 3 of 8").first.wait_for(timeout=30_000)
        shot(page, "eval_03_condition2")
        # a reload of the tab resumes at the same episode, through its session key
        page.reload()
        page.get_by_role("button", name="Continue").wait_for(timeout=30_000)
        assert "websocket=" not in page.url
        page.get_by_role("button", name="Continue").click()
        page.get_by_text("situation 3 of 8").first.wait_for(timeout=30_000)
        assert cursor(settings, pid) == at == 11
        # the server dies: what was committed stays
        srv.kill9()
        with session_scope(settings.db_url) as db:
            rows = db.query(SurveyResponse).filter_by(participant_id=pid).all()
            assert len(rows) == 3 and {r.questionnaire for r in rows} == {"evaluation"}
            assert db.query(EvaluationRating).count() == 1
        assert cursor(settings, pid) == 11
        srv.start()
        page.reload()
        open_scene(page, url, button="Continue")
        page.get_by_role("button", name="Continue").click()
        page.get_by_text("situation 3 of 8").first.wait_for(timeout=30_000)
        for _ in range(6):
            watch_episode(at)
            at += 1
        survey(at, ANSWERS[1], "situation 1 of 8")
        at += 1
        for _ in range(8):
            watch_episode(at)
            at += 1
        survey(at, ANSWERS[2], "Personalised robot navigation")
        at += 1
        shot(page, "eval_04_final")
        survey(at, FINAL, "All your answers are saved")
        shot(page, "eval_05_thank_you")
        texts.append(page.inner_text("body"))
        elapsed = time.monotonic() - started
    finally:
        ctx.close()
        srv.stop()

    with session_scope(settings.db_url) as db:
        ev = db.query(Evaluation).filter_by(participant_id=pid).one()
        assert ev.finished_at is not None and ev.cursor == 28
        ratings = db.query(EvaluationRating).order_by(EvaluationRating.id).all()
        surveys = [r for r in ratings if r.questionnaire == "evaluation"]
        assert [r.condition for r in surveys] == ev.order  # in the recorded order
        assert [r.position for r in surveys] == [1, 2, 3]
        assert [r.label for r in surveys] == [ev.labels[c] for c in ev.order]
        assert all(len(r.episodes_rated) == 8 and r.session_id for r in surveys)
        for r, scores in zip(surveys, ANSWERS, strict=True):
            got = {a.item: a.score for a in db.query(SurveyResponse).filter_by(
                participant_id=pid, questionnaire="evaluation", condition=r.condition)}
            assert list(got.values()) == list(scores)
        final = db.query(SurveyResponse).filter_by(questionnaire="personalisation_importance")
        assert sorted(a.score for a in final) == sorted(FINAL)
    # blinding: no approach name in any page text or websocket message
    seen = [s for f in frames for s in frame_strings(f)]
    assert len(frames) > 100 and any("Robot" in s for s in seen)
    leaks = sorted({s[:200] for s in seen + texts if FORBIDDEN.search(s)})
    assert not leaks, f"approach names reached the participant: {leaks}"
    print(f"evaluation session: {elapsed:.0f} s in the browser")  # noqa: T201
