"""Dashboard actions over a real app and SQLite file: starting a training with overrides (the
REST API's own messages), the evaluation (prepare, open, blinded progress and answers, unblinded
after the end; the episodes computed by the real queue task's body from real tiny policies), the
real-robot run (mark done, answers entered on the participant's behalf, audited), a demo's replay
frames and the live training curve."""

from __future__ import annotations

import html
import json
import re

import numpy as np
import pytest
from fastapi.testclient import TestClient
from sqlalchemy import select

from demos.personas import persona_strokes
from demos.processing import process_stroke
from server.dashboard.curve import PAD_T, curve_svg
from server.db import session_scope
from server.models import AuditEvent, StudySession, SurveyResponse, TrainingJob
from server.models.dashboard_realrobot import RealRobotRun
from server.models.evaluation import Evaluation
from server.services import evaluation
from sim.robot import ROBOT_RADIUS
from study.questionnaires import PERSONALISATION_IMPORTANCE
from tests.fixtures.evaluation_policies import install
from tests.server.conftest import API, Server, make_server

APPROACH_NAMES = re.compile(r"(?i)\b(ours|own_policy|own policy|dwa|social_cost|sc)\b")
REAL_ROBOT = {"q1_comfort": 4, "q2_preference_reflected": 5, "q3_natural_transition": 3}


@pytest.fixture(scope="module")
def srv(tmp_path_factory) -> Server:
    strokes = persona_strokes("front-curve", "room")
    s = make_server(tmp_path_factory.mktemp("dash-actions") / "data", strokes)
    yield s
    s.client.close()


def signed_in(srv: Server) -> tuple[TestClient, str]:
    c = TestClient(srv.client.app, raise_server_exceptions=False)
    token = re.search(r'name="csrf" value="([^"]+)"', c.get("/login").text).group(1)
    r = c.post("/login", data={"username": srv.username, "password": srv.password,
                               "csrf": token}, follow_redirects=False)
    assert r.status_code == 303, r.text
    return c, re.search(r'name="csrf" value="([^"]+)"', c.get("/").text).group(1)


def alert(text: str) -> str:
    return html.unescape(re.search(r'role="alert"[^>]*>(?:<li>)?([^<]+)<', text).group(1))


def test_training_overrides_give_the_rest_apis_messages(srv: Server) -> None:
    study = srv.study(training_preset="paper")
    p = srv.participant(study["id"])
    srv.demo(p)
    c, csrf = signed_in(srv)
    url = f"/participants/{p.id}/training"
    for fields, body in (({"epochs": "0"}, {"epochs": 0}),
                         ({"epochs": "9000"}, {"epochs": 9000}),
                         ({"other": "hiden = [8]"}, {"hiden": [8]}),
                         ({"other": "device = tpu"}, {"device": "tpu"})):
        r = c.post(url, data={"csrf": csrf, "layout": "room", **fields})
        rest = srv.client.post(f"{API}/participants/{p.id}/training-jobs",
                               json={"layout": "room", "overrides": body}, headers=srv.exp)
        assert r.status_code == rest.status_code == 422, (r.text[:300], rest.text)
        assert alert(r.text) == rest.json()["detail"]
        assert f'value="{fields["epochs"]}"' in r.text if "epochs" in fields else \
            fields["other"] in r.text  # what was typed stays
    r = c.post(url, data={"csrf": csrf, "layout": "room", "other": "seed 3"})
    assert r.status_code == 422 and "name = value" in alert(r.text)
    r = c.post(url, data={"csrf": csrf, "layout": "room", "preset": "warp"})
    assert r.status_code == 422 and alert(r.text).startswith("preset: unknown preset 'warp'")
    with session_scope(srv.settings.db_url) as db:
        assert db.scalar(select(TrainingJob).where(TrainingJob.participant_id == p.id)) is None
    # valid: another preset with two fields overridden; and the study's preset untouched
    r = c.post(url, data={"csrf": csrf, "layout": "room", "preset": "fast", "epochs": "2",
                          "other": "seed = 3\nhidden = [16, 16]"})
    assert r.status_code == 200, r.text[:500]
    assert 'hx-swap-oob="true"' in r.text and "queued: room, preset fast" in r.text
    r = c.post(url, data={"csrf": csrf, "layout": "room"})
    assert r.status_code == 200
    with session_scope(srv.settings.db_url) as db:
        jobs = db.scalars(select(TrainingJob).where(TrainingJob.participant_id == p.id)
                          .order_by(TrainingJob.id)).all()
        assert [j.preset for j in jobs] == ["fast", "paper"]
        assert (jobs[0].total_epochs, jobs[0].config["seed"], jobs[0].config["hidden"]) == (
            2, 3, [16, 16])
        assert jobs[1].total_epochs == 800  # the paper preset's own schedule


def _watch_and_rate(db, ev: Evaluation, answers: dict[str, int], upto: int) -> None:
    """The participant's session, through the evaluation service as the scene calls it."""
    evaluation.start_session(db, ev=ev)
    plan = evaluation.plan_of(ev)
    while ev.cursor < min(upto, len(plan.steps)):
        step = plan.steps[ev.cursor]
        if step.kind == "episode":
            evaluation.record_view(db, ev=ev, episode=evaluation.episode_for(db, ev, step),
                                   view="eye")
            evaluation.advance(db, ev=ev, at=ev.cursor)
        elif step.kind == "survey":
            evaluation.submit_rating(db, ev=ev, at=ev.cursor, answers=answers)
        else:
            evaluation.submit_rating(db, ev=ev, at=ev.cursor, answers=dict(zip(
                [i.id for i in PERSONALISATION_IMPORTANCE.items], (5, 4, 2), strict=True)))


def section(c: TestClient, pid: int) -> str:
    r = c.get(f"/participants/{pid}/evaluation")
    assert r.status_code == 200
    return r.text


def test_evaluation_prepare_open_and_blinded_until_the_end(srv: Server) -> None:
    study = srv.study()
    p = srv.participant(study["id"])
    c, csrf = signed_in(srv)
    assert "Prepare evaluation" not in c.get(f"/studies/{study['id']}/grid").text
    assert "It can be prepared once" in section(c, p.id)  # no policies: no button
    install(srv.settings, p.id, preset="paper")
    grid = c.get(f"/studies/{study['id']}/grid").text
    assert f'aria-label="Prepare the evaluation of {p.code}"' in grid
    r = c.post(f"/participants/{p.id}/evaluation/prepare",
               data={"csrf": csrf, "back": "grid", "playback_speed": "99"})
    assert r.status_code == 422 and alert(r.text) == "playback_speed: must be > 0 and <= 50.0, " \
        "got 99.0"
    r = c.post(f"/participants/{p.id}/evaluation/prepare",
               data={"csrf": csrf, "back": "grid", "playback_speed": "20"})
    assert r.status_code == 200 and "computing its 24 episodes" in r.text
    with session_scope(srv.settings.db_url) as db:
        ev_id = db.scalar(select(Evaluation.id).where(Evaluation.participant_id == p.id))
    assert "Computing episodes (0 of 24 stored)" in section(c, p.id)
    assert evaluation.compute_episodes(srv.settings, ev_id) == "ready"  # the queue task's body
    grid = c.get(f"/studies/{study['id']}/grid").text
    assert "ready · 24 episodes" in grid and "Open evaluation session" in grid
    r = c.post(f"/participants/{p.id}/evaluation/open", data={"csrf": csrf})
    assert r.status_code == 200 and "Session open" in r.text
    assert "watched 0 of 24 episodes · rated 0 of 24" in r.text
    # the participant watches condition 1 (8 episodes) and rates it, then 4 of condition 2
    with session_scope(srv.settings.db_url) as db:
        ev = db.get(Evaluation, ev_id)
        first_label = ev.labels[ev.order[0]]
        _watch_and_rate(db, ev, {"q1_comfort": 4, "q2_unpleasant_closeness": 2,
                                 "q3_preference_reflected": 5}, upto=9 + 4)
    text = section(c, p.id)
    assert "watched 12 of 24 episodes · rated 8 of 24" in text
    assert f"1. {first_label}</caption>" in text and "not rated yet" in text
    assert "q1_comfort 4" in text and "(blinded until" in text
    assert text.count("1×") == 12  # each watched episode once
    assert 'hx-trigger="every 2s"' in text  # polled while the session runs
    page = c.get(f"/participants/{p.id}").text
    assert not APPROACH_NAMES.search(re.sub(r"<[^>]+>", " ", section(c, p.id)))
    assert "<td>stored</td>" in text and not re.search(r"<td>(success|collision|timeout)</td>",
                                                       text)  # outcomes would name a robot
    answers = page[page.index('id="ans-h"'):page.index('id="train-h"')]
    assert first_label in answers and not APPROACH_NAMES.search(re.sub(r"<[^>]+>", " ",
                                                                         answers))
    assert "open · watched 12 of 24 episodes · rated 8 of 24" in c.get(
        f"/studies/{study['id']}/grid").text
    with session_scope(srv.settings.db_url) as db:
        ev = db.get(Evaluation, ev_id)
        _watch_and_rate(db, ev, {"q1_comfort": 3, "q2_unpleasant_closeness": 3,
                                 "q3_preference_reflected": 3}, upto=10 ** 6)
        labels = dict(ev.labels)
    text = section(c, p.id)
    assert "Finished" in text and "rated 24 of 24" in text and "(blinded" not in text
    assert "<td>stored</td>" not in text and text.count("<td>success</td>") + text.count(
        "<td>collision</td>") + text.count("<td>timeout</td>") == 24
    assert f"{labels['own_policy']} = Ours" in text and f"{labels['dwa']} = DWA" in text
    assert "Final questionnaire:" in text
    assert f">{PERSONALISATION_IMPORTANCE.items[0].id} 5</span>" in text
    assert 'hx-trigger' not in text.split(">", 1)[0]  # no polling once finished
    assert "finished</span> · rated 24 of 24 episodes" in c.get(
        f"/studies/{study['id']}/grid").text
    r = c.post(f"/participants/{p.id}/evaluation/prepare", data={"csrf": csrf})
    assert r.status_code == 422 and "already prepared" in alert(r.text)


def test_real_robot_run_marked_done_and_answers_entered_on_their_behalf(srv: Server) -> None:
    study = srv.study()
    p = srv.participant(study["id"])
    other = srv.participant(study["id"])
    c, csrf = signed_in(srv)
    base = f"/participants/{p.id}/real-robot"
    r = c.post(f"{base}/answers", data={"csrf": csrf, **{k: str(v) for k, v in
                                                        REAL_ROBOT.items()}})
    assert r.status_code == 422 and alert(r.text) == f"mark {p.code}'s real-robot run done first"
    assert "Mark the real-robot run done" in c.get(f"/participants/{p.id}").text
    r = c.post(f"{base}/done", data={"csrf": csrf, "policy_id": "999999"})
    assert r.status_code == 422 and "is not one of" in alert(r.text)
    r = c.post(f"{base}/done", data={"csrf": csrf, "policy_id": ""})
    assert r.status_code == 200 and f"<strong>Done</strong> · marked by {srv.username}" in r.text
    r = c.post(f"{base}/done", data={"csrf": csrf})
    assert r.status_code == 422 and "marked done already" in alert(r.text)
    row = re.search(rf'<tr id="row-{p.code}">.*?</tr>', c.get(
        f"/studies/{study['id']}/grid").text, re.S).group(0)
    assert "✓ done" in row
    r = c.post(f"{base}/answers", data={"csrf": csrf, "q1_comfort": "4",
                                        "q2_preference_reflected": "5"})
    assert r.status_code == 422
    assert alert(r.text) == "missing answer(s) for 'real_robot': q3_natural_transition"
    assert 'value="5" checked' in r.text  # what was chosen stays chosen
    r = c.post(f"{base}/answers", data={"csrf": csrf, **{k: str(v) for k, v in
                                                        REAL_ROBOT.items()}})
    assert r.status_code == 200 and f"Entered by {srv.username} on {p.code}'s behalf" in r.text
    r = c.post(f"{base}/answers", data={"csrf": csrf, **{k: str(v) for k, v in
                                                        REAL_ROBOT.items()}})
    assert r.status_code == 422 and "entered already" in alert(r.text)
    with session_scope(srv.settings.db_url) as db:
        run = db.scalar(select(RealRobotRun).where(RealRobotRun.participant_id == p.id))
        rows = db.scalars(select(SurveyResponse).where(
            SurveyResponse.participant_id == p.id)).all()
        assert {r.item: r.score for r in rows} == REAL_ROBOT
        assert {r.session_id for r in rows} == {run.session_id}  # the run's own session
        s = db.get(StudySession, run.session_id)
        assert s.kind == "real_robot" and s.ended_at is not None
        assert run.marked_by == run.answers_entered_by
        assert run.marked_by.startswith("experimenter:")
        actions = [a for (a,) in db.execute(select(AuditEvent.action).where(
            AuditEvent.actor == run.marked_by, AuditEvent.action.like("real_robot.%")))]
        assert actions == ["real_robot.done", "real_robot.survey"]
        assert db.scalar(select(RealRobotRun).where(
            RealRobotRun.participant_id == other.id)) is None


def test_replay_frames_follow_the_executed_path(srv: Server) -> None:
    study = srv.study()
    p = srv.participant(study["id"])
    demo = srv.demo(p, srv.strokes[1])
    c, _ = signed_in(srv)
    r = c.get(f"/demonstrations/{demo['id']}/replay")
    assert r.status_code == 200
    fig = re.search(r'<figure class="replay"[^>]*>', r.text).group(0)
    frames = np.array(json.loads(html.unescape(re.search(r'data-frames="([^"]+)"',
                                                         fig).group(1))))
    radius = float(re.search(r'data-radius="([\d.]+)"', fig).group(1))
    w, h = (int(x) for x in re.search(r'viewBox="0 0 (\d+) (\d+)"', r.text).groups())
    executed = process_stroke(srv.strokes[1])
    assert len(frames) == len(executed.path)
    np.testing.assert_allclose(frames[:, 0], executed.times, atol=1e-3)
    assert (frames[:, 1].min() > 0 and frames[:, 1].max() < w and frames[:, 2].min() > 0
            and frames[:, 2].max() < h)
    # pixels are metres times one scale, y pointing down: the path's length and turns agree
    scale = radius / ROBOT_RADIUS
    px_len = np.linalg.norm(np.diff(frames[:, 1:3], axis=0), axis=1).sum()
    m_len = np.linalg.norm(np.diff(executed.path[:, :2], axis=0), axis=1).sum()
    assert px_len == pytest.approx(m_len * scale, rel=0.01)
    dy_px, dy_m = frames[-1, 2] - frames[0, 2], executed.path[-1, 1] - executed.path[0, 1]
    assert dy_px == pytest.approx(-dy_m * scale, abs=1.0)
    heading = np.hypot(frames[:, 3] - frames[:, 1], frames[:, 4] - frames[:, 2])
    np.testing.assert_allclose(heading, radius, atol=0.3)
    assert 'id="replay-pos-' in r.text and "Play replay of demo" in r.text


def test_the_curve_is_drawn_from_the_metric_rows() -> None:
    rows = [{"epoch": e, "success_rate": s, "collision_rate": 1 - s, "timeout_rate": 0.0,
             "bc_loss": 2.0 / e, "critic_loss": 0.5} for e, s in ((1, 0.0), (2, 0.5), (3, 1.0))]
    svg = str(curve_svg(7, rows, total_epochs=6))
    assert 'data-epochs="3"' in svg and "3 of 6 epochs, success rate 1.00 at the last" in svg
    pts = {m[0]: [tuple(map(float, p.split(","))) for p in m[1].split()] for m in re.findall(
        r'data-series="(\w+)" data-points="\d+" points="([^"]+)"', svg)}
    assert set(pts) == {"success_rate", "collision_rate", "timeout_rate", "bc_loss",
                        "critic_loss"}
    success = pts["success_rate"]
    assert len(success) == 3 and success[-1][1] == PAD_T  # 1.0 at the top of the rates panel
    assert success[0][0] < success[1][0] < success[2][0]  # epochs left to right
    assert success[2][0] - success[0][0] == pytest.approx(2 * (success[1][0] - success[0][0]),
                                                          abs=0.2)  # 0.1 px rounding
    assert pts["bc_loss"][0][1] < pts["bc_loss"][-1][1]  # 2.0 (top) falls to 0.67
    assert 'data-epochs="0"' in str(curve_svg(7, [], total_epochs=6))
