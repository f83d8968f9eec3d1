"""Preparing and opening a participant's evaluation session over REST, with a real huey
consumer computing the episodes from real (tiny) trained policies.

- the study's order design: six counterbalanced participants hold every position twice, a fixed
  study gives SC -> DWA -> Ours to all; the order is recorded at preparation and never changes;
- preparing or opening before policies exist is a 409 that says so;
- the queue task stores conditions x layouts x 4 scenarios episodes with their provenance.
"""

from __future__ import annotations

import hashlib
import random

import numpy as np
import pytest
from sqlalchemy import select

from demos.personas import persona_strokes
from server.db import session_scope
from server.models import Demonstration, SessionKind, StudySession, SurveyResponse
from server.models.evaluation import EvaluationEpisode
from server.worker import get_huey
from sim.layout import layout_hash
from study.conditions import LABELS, carryover_counts, position_counts
from tests.fixtures.evaluation_policies import install
from tests.server.conftest import API, Participant, Server


def room_scenario_0_strokes():
    """Two of the front-curve persona's accepted strokes of room scenario 0."""
    return persona_strokes("front-curve", "room", scenarios=[0])[:2]


def prepare(srv: Server, p: Participant, status: int = 202, **body) -> dict:
    r = srv.client.post(f"{API}/participants/{p.id}/evaluation", json=body, headers=srv.exp)
    assert r.status_code == status, r.text
    return r.json()


@pytest.fixture
def consumer(server: Server):
    """A real huey consumer (threads) on the test server's queue."""
    c = get_huey(server.settings).create_consumer(workers=1, worker_type="thread",
                                                  periodic=False)
    c.start()
    yield c
    c.stop(graceful=True)


def wait_ready(srv: Server, p: Participant, timeout: float = 240) -> dict:
    import time

    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        ev = srv.client.get(f"{API}/participants/{p.id}/evaluation", headers=srv.exp).json()
        if ev["status"] != "computing":
            return ev
        time.sleep(0.5)
    raise AssertionError("the evaluation's episodes were not computed in time")


def test_six_counterbalanced_participants_hold_every_position_twice(server: Server) -> None:
    study = server.study()
    people = [server.participant(study["id"]) for _ in range(6)]
    for p in people:
        install(server.settings, p.id, preset="paper")
    # prepared out of enrolment order: the order follows enrolment, not preparation
    for p in random.Random(3).sample(people, 6):
        prepare(server, p)
    evs = [server.client.get(f"{API}/participants/{p.id}/evaluation",
                             headers=server.exp).json() for p in people]
    orders = [tuple(e["order"]) for e in evs]
    assert [e["rank"] for e in evs] == list(range(6)) and len(set(orders)) == 6
    assert all(c == [2, 2, 2] for c in position_counts(orders).values())
    assert set(carryover_counts(orders).values()) == {2}
    for e in evs:
        assert e["design"] == "counterbalanced"
        assert sorted(e["labels"].values()) == list(LABELS)
        assert set(e["labels"]) == set(e["order"])
    # recorded, never changed: a second preparation is refused, and so is another design
    again = prepare(server, people[0], status=409)
    assert "already prepared" in again["detail"] and "never changes" in again["detail"]
    r = server.client.put(f"{API}/studies/{study['id']}/condition-order",
                          json={"condition_order": "fixed"}, headers=server.exp)
    assert r.status_code == 409 and "6 prepared evaluation(s)" in r.json()["detail"]
    assert server.client.get(f"{API}/participants/{people[0].id}/evaluation",
                             headers=server.exp).json()["order"] == evs[0]["order"]


def test_a_fixed_study_gives_the_papers_order_to_all(server: Server) -> None:
    study = server.study()
    r = server.client.put(f"{API}/studies/{study['id']}/condition-order",
                          json={"condition_order": "fixed"}, headers=server.exp)
    assert r.status_code == 200, r.text
    bad = server.client.put(f"{API}/studies/{study['id']}/condition-order",
                            json={"condition_order": "latin"}, headers=server.exp)
    assert bad.status_code == 422 and "condition_order" in bad.json()["detail"]
    for _ in range(4):
        p = server.participant(study["id"])
        install(server.settings, p.id, preset="paper")
        ev = prepare(server, p)
        assert ev["order"] == ["social_cost", "dwa", "own_policy"] and ev["design"] == "fixed"


def test_before_policies_exist_everything_says_so(server: Server) -> None:
    study = server.study()
    p = server.participant(study["id"])
    r = server.client.post(f"{API}/participants/{p.id}/evaluation/open", headers=server.exp)
    assert r.status_code == 409 and "not prepared yet" in r.json()["detail"]
    assert "trained policies" in r.json()["detail"]
    err = prepare(server, p, status=409)["detail"]
    assert f"participant {p.code} has no policy yet in layout 'corridor'" in err
    assert "preset 'paper'" in err
    # a policy of the wrong preset is no default either
    install(server.settings, p.id, preset="fast")
    assert "no policy yet" in prepare(server, p, status=409)["detail"]
    assert server.client.get(f"{API}/participants/{p.id}/evaluation",
                             headers=server.exp).status_code == 409
    # the participant's own token is no experimenter login
    r = server.client.post(f"{API}/participants/{p.id}/evaluation", json={}, headers=p.headers)
    assert r.status_code == 403
    # naming the fast policies explicitly approves them
    from server.models import Policy

    with session_scope(server.settings.db_url) as db:
        ids = {pol.layout: pol.id for pol in db.query(Policy).filter_by(participant_id=p.id)}
    ev = prepare(server, p, policy_ids=ids)
    assert ev["policy_ids"] == ids and ev["status"] == "computing"
    r = server.client.post(f"{API}/participants/{p.id}/evaluation/open", headers=server.exp)
    assert r.status_code == 409 and "still being computed" in r.json()["detail"]
    other = server.participant(study["id"])
    r = server.client.post(f"{API}/participants/{other.id}/evaluation",
                           json={"policy_ids": {"room": ids["room"]}}, headers=server.exp)
    assert r.status_code == 404 and "not one of participant" in r.json()["detail"]


def test_the_queue_task_stores_every_episode_with_provenance(server: Server, consumer) -> None:
    study = server.study()
    p = server.participant(study["id"])
    policy_ids = install(server.settings, p.id, preset="paper")
    newest = install(server.settings, p.id, preset="paper")  # the default is the newest
    # two kept demonstrations of room scenario 0, for the Fréchet distances
    demo_ids = [server.demo(p, stroke)["id"] for stroke in room_scenario_0_strokes()]
    ev = prepare(server, p, playback_speed=20)
    assert ev["policy_ids"] == newest != policy_ids
    ev = wait_ready(server, p)
    assert ev["status"] == "ready", ev
    eps = server.client.get(f"{API}/participants/{p.id}/evaluation/episodes",
                            headers=server.exp).json()
    assert len(eps) == 24
    assert {(e["condition"], e["layout"], e["scenario"]) for e in eps} == {
        (c, lay, k) for c in ev["order"] for lay in ("corridor", "room") for k in range(4)}
    from server.models import Policy

    for e in eps:
        assert e["layout_hash"] == layout_hash(e["layout"]) and e["seed"] == 0
        assert e["outcome"] in ("success", "collision", "timeout") and e["steps"] >= 1
        assert {"path_length_ratio", "min_human_distance", "path_area"} <= set(e["metrics"])
        assert len(e["start"]) == 3 and len(e["goal"]) == 2
        c = e["controller"]
        if e["condition"] == "own_policy":
            assert c["policy_id"] == newest[e["layout"]]
            with session_scope(server.settings.db_url) as db:
                d = server.settings.data_dir / db.get(Policy, c["policy_id"]).directory
            assert c["checkpoint_sha256"] == hashlib.sha256(
                (d / "checkpoint.pt").read_bytes()).hexdigest()
            assert c["policy_file_sha256"] == hashlib.sha256(
                (d / "policy.ts").read_bytes()).hexdigest()
        else:
            assert c["kind"] == "planner" and c["name"] == e["condition"]
            assert c["params"]  # every number of the planner
    # planners reach the goal of every scenario (the baselines issue's bar)
    assert all(e["outcome"] == "success" for e in eps if e["condition"] != "own_policy")
    full = server.client.get(f"{API}/participants/{p.id}/evaluation/episodes",
                             params={"trajectory": "true"}, headers=server.exp).json()
    assert all(len(e["trajectory"]) == e["steps"] + 1 for e in full)
    # open it; the participant's own view is blinded
    r = server.client.post(f"{API}/participants/{p.id}/evaluation/open", headers=server.exp)
    assert r.status_code == 200 and r.json()["opened"] and r.json()["playback_speed"] == 20
    mine = server.client.get(f"{API}/participants/{p.id}/evaluation", headers=p.headers).json()
    assert set(mine) == {"status", "opened", "steps_done", "steps_total", "finished"}
    assert mine["steps_total"] == 28 and mine["steps_done"] == 0
    # the per-episode navigation metrics export (unblinded, experimenters only)
    r = server.client.get(f"{API}/studies/{study['id']}/evaluation-episodes",
                          params={"format": "json"}, headers=server.exp)
    rows = r.json()["rows"]
    assert len(rows) == 24 and {row["participant"] for row in rows} == {p.code}
    assert {row["position"] for row in rows if row["condition"] == ev["order"][0]} == {1}
    assert all(row["label_shown"] == ev["labels"][row["condition"]] for row in rows)
    assert all(isinstance(row["min_human_distance"], float) for row in rows)
    csv = server.client.get(f"{API}/studies/{study['id']}/evaluation-episodes",
                            headers=server.exp).text
    assert csv.splitlines()[0].startswith("participant,condition,label_shown,position")
    assert len(csv.splitlines()) == 25
    assert server.client.get(f"{API}/studies/{study['id']}/evaluation-episodes",
                             headers=p.headers).status_code == 403
    # the same rows in the study's exports, and the Fig. 4 e-g box plots drawn from them
    table = server.client.get(f"{API}/studies/{study['id']}/exports/evaluation-episodes",
                              headers=server.exp)
    assert table.status_code == 200, table.text
    assert len([ln for ln in table.text.splitlines() if not ln.startswith("#")]) == 25
    fig = server.client.get(f"{API}/studies/{study['id']}/analysis/figures/trajectory-metrics",
                            params={"format": "svg"}, headers=server.exp)
    assert fig.status_code == 200 and fig.text.lstrip().startswith("<?xml")
    assert "min. human distance" in fig.text and "path area" in fig.text
    # the paired tests on the navigation metrics, per layout (one participant: n = 1 pairs),
    # with the Fréchet distance to the own demonstrations and the demos-Ours pair
    a = server.client.get(f"{API}/studies/{study['id']}/evaluation-metrics/analysis",
                          headers=server.exp).json()
    metrics = ("path_length_ratio", "min_human_distance", "path_area", "frechet_to_demos")
    assert len(a["tests"]) == 2 * 4 * 4  # layouts x metrics x (3 condition pairs + demos-Ours)
    assert {(t["layout"], t["metric"]) for t in a["tests"]} == {
        (lay, m) for lay in ("corridor", "room") for m in metrics}
    assert all(t["family_size"] == 4 for t in a["tests"])
    incomplete = {(t["layout"], t["metric"], t["pair"]): t["n_incomplete"] for t in a["tests"]}
    # the participant demonstrated in the room only (scenario 0): complete there, not in the
    # corridor, where neither the demos nor any Fréchet distance exist
    assert all(incomplete[("room", m, pair)] == 0 for m in metrics
               for pair in ("Ours-SC", "Ours-DWA", "SC-DWA", "demos-Ours"))
    assert all(incomplete[("corridor", m, pair)] == 0 for m in metrics[:3]
               for pair in ("Ours-SC", "Ours-DWA", "SC-DWA"))
    assert incomplete[("corridor", "path_area", "demos-Ours")] == 1
    pairs = {(t["layout"], t["metric"], t["pair"]): t["n_pairs"] for t in a["tests"]}
    assert pairs[("corridor", "frechet_to_demos", "Ours-SC")] == 0  # nothing to compare
    assert pairs[("room", "frechet_to_demos", "demos-Ours")] == 1
    assert a["settings"]["zero_method"] == "wilcox" and "scipy" in a["software"]
    # each Fréchet distance is the mean over the own demos of the scenario
    from server.services.demos import unpack_demo
    from server.services.episode_metrics import metric_rows
    from sim.metrics import frechet_distance

    with session_scope(server.settings.db_url) as db:
        rows = metric_rows(db, study_id=study["id"])
        paths = [unpack_demo(db.get(Demonstration, d).transitions).path for d in demo_ids]
        episode = db.scalar(select(EvaluationEpisode).where(
            EvaluationEpisode.condition == "own_policy", EvaluationEpisode.layout == "room",
            EvaluationEpisode.scenario == 0))
        trajectory = np.asarray(episode.trajectory)[:, 1:3]
    ours = next(r for r in rows if (r["condition"], r["layout"], r["scenario"])
                == ("own_policy", "room", 0))
    assert ours["frechet_to_demos"] == pytest.approx(
        np.mean([frechet_distance(trajectory, q[:, :2]) for q in paths]))
    demo_rows = [r for r in rows if r["condition"] == "demos"]
    assert len(demo_rows) == 2 and demo_rows[0]["frechet_to_demos"] == pytest.approx(
        frechet_distance(paths[0][:, :2], paths[1][:, :2]))  # a demo: to the other one
    assert all(r["frechet_to_demos"] is None for r in rows if r["layout"] == "corridor")


def test_real_robot_questionnaire_entered_by_the_experimenter(server: Server) -> None:
    study = server.study()
    p = server.participant(study["id"])
    answers = {"q1_comfort": 4, "q2_preference_reflected": 5, "q3_natural_transition": 3}
    bad = server.client.post(f"{API}/participants/{p.id}/real-robot-survey",
                             json={"answers": {"q1_comfort": 4}}, headers=server.exp)
    assert bad.status_code == 422 and "missing answer(s)" in bad.json()["detail"]
    assert server.count(StudySession, participant_id=p.id) == 0  # nothing half-written
    r = server.client.post(f"{API}/participants/{p.id}/real-robot-survey",
                           json={"answers": answers}, headers=server.exp)
    assert r.status_code == 201, r.text
    assert server.count(SurveyResponse, participant_id=p.id, questionnaire="real_robot",
                        condition="own_policy", session_id=r.json()["session_id"]) == 3
    assert server.count(StudySession, participant_id=p.id, kind=SessionKind.REAL_ROBOT) == 1
    from server.models import AuditEvent

    with session_scope(server.settings.db_url) as db:
        ev = db.query(AuditEvent).filter_by(action="real_robot.survey").one()
        assert ev.actor.startswith("experimenter:")


def test_ratings_carry_condition_position_label_and_episodes(server: Server,
                                                            consumer) -> None:
    """The scene's service calls: every step committed; a rating out of turn or with bad
    answers is refused and writes nothing; the answers reach the long export with their
    label, position and episodes rated."""
    from server.errors import Conflict, Invalid
    from server.models import Participant as Row
    from server.models.evaluation import EvaluationRating
    from server.services import evaluation
    from server.services.exports import answer_rows

    study = server.study()
    p = server.participant(study["id"])
    install(server.settings, p.id, preset="paper")
    prepare(server, p)
    ev = wait_ready(server, p)
    answers = {"q1_comfort": 4, "q2_unpleasant_closeness": 2, "q3_preference_reflected": 5}
    with session_scope(server.settings.db_url) as db:
        e = evaluation.get_evaluation(db, db.get(Row, p.id))
        sid = evaluation.start_session(db, ev=e)
        assert evaluation.start_session(db, ev=e) == sid  # a reload keeps the session
        with pytest.raises(Conflict, match="not the ones the session asks for now"):
            evaluation.submit_rating(db, ev=e, at=0, answers=answers)
        for at in range(8):
            assert evaluation.advance(db, ev=e, at=at) == at + 1
        assert evaluation.advance(db, ev=e, at=3) == 8  # a stale click changes nothing
        with pytest.raises(Invalid, match="missing answer"):
            evaluation.submit_rating(db, ev=e, at=8, answers={"q1_comfort": 4})
        db.rollback()
        assert db.query(EvaluationRating).count() == 0 and e.cursor == 8
        rating = evaluation.submit_rating(db, ev=e, at=8, answers=answers)
        assert (rating.condition, rating.position, rating.label) == (
            ev["order"][0], 1, ev["labels"][ev["order"][0]])
        assert len(rating.episodes_rated) == 8 and rating.session_id == sid
        assert e.cursor == 9
        rows = [r for r in answer_rows(db, study_id=study["id"]) if r["participant"] == p.code]
    assert len(rows) == 3
    assert {(r["condition"], r["label_shown"], r["position"], r["episodes_rated"])
            for r in rows} == {(ev["order"][0], ev["labels"][ev["order"][0]], 1, 8)}
    assert all(r["session_kind"] == "evaluation" for r in rows)
