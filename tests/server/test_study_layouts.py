"""A study's chosen layouts and questionnaires reach the participant-facing parts: the scene's
demonstration plan and pair order, the REST and scene progress, the evaluation's preparation,
episodes and steps, the scene's "situation k of n", and the thank-you texts. Real SQLite files,
the real services the scene calls, and a real (tiny) trained policy for the evaluation."""

from __future__ import annotations

from collections import Counter
from pathlib import Path

import pytest
from sqlalchemy import select

from server.db import session_scope
from server.models import Experimenter, Participant, StudySession
from server.models.evaluation import EvaluationEpisode
from server.scene.demo_progress import load_demo_progress
from server.scene.evaluation import (
    THANKS,
    THANKS_WATCHED,
    EvaluationSession,
    intro_text,
    thanks_text,
)
from server.scene.order import recorded_order
from server.services import evaluation, membership
from sim.layout import get_layout
from study.protocol import DEMO_LAYOUTS, study_layouts
from tests.fixtures.evaluation_policies import install
from tests.server.conftest import API, EXP_USER, Server, make_server

ROOM_PAIRS = [s.id for s in get_layout("room").scenarios]


@pytest.fixture
def srv(tmp_path: Path, strokes):
    s = make_server(tmp_path / "data", strokes)
    yield s
    s.client.close()


def choose(srv: Server, study_id: int, *, layouts: list[str],
           questionnaires: list[str] | None = None) -> None:
    """What the dashboard's create-study form stores."""
    with session_scope(srv.settings.db_url) as db:
        alice = db.scalar(select(Experimenter).where(Experimenter.username == EXP_USER))
        membership.set_options(db, by=alice, study_id=study_id, condition_order="fixed",
                               layouts=layouts, questionnaires=questionnaires)


def test_the_layout_order_of_a_study() -> None:
    assert study_layouts(None) == study_layouts([]) == DEMO_LAYOUTS == ("corridor", "room")
    assert study_layouts(["room", "corridor"]) == ("corridor", "room")  # the protocol's order
    assert study_layouts(["zeta", "room", "alpha"]) == ("room", "alpha", "zeta")
    assert study_layouts(["room"]) == ("room",)


def test_a_room_only_study_demonstrates_and_counts_the_room_only(srv: Server) -> None:
    study = srv.study("room only")
    choose(srv, study["id"], layouts=["room"], questionnaires=["evaluation"])
    p = srv.participant(study["id"])
    with session_scope(srv.settings.db_url) as db:
        pr = load_demo_progress(db, db.get(Participant, p.id), record=True)
        assert pr.plan.layouts == ("room",) and pr.demos_total == 3 * 4
        assert pr.steps == tuple(("room", k) for k in ROOM_PAIRS)
        assert pr.current == ("room", 0) and pr.label() == "room, pair 1 of 4, demo 1 of 3"
        assert [tuple(s) for s in recorded_order(db, p.id).steps] == list(pr.steps)
    rest = srv.client.get(f"{API}/participants/{p.id}/progress", headers=p.headers).json()
    assert [lay["layout"] for lay in rest["layouts"]] == ["room"]
    assert sum(s["needed"] for s in rest["layouts"][0]["scenarios"]) == 12
    per_pair: Counter[int] = Counter()
    for stroke in srv.strokes:  # the front-curve persona's room strokes: 3 or more per pair
        if per_pair[stroke.scenario] < 3:
            srv.demo(p, stroke)
            per_pair[stroke.scenario] += 1
    with session_scope(srv.settings.db_url) as db:
        pr = load_demo_progress(db, db.get(Participant, p.id))
        # no closing questionnaire chosen: the session ends once the room is done
        assert pr.current is None and pr.demos_done == 12 and pr.percent == 100.0
        assert pr.finished and not pr.ask_questionnaire
    rest = srv.client.get(f"{API}/participants/{p.id}/progress", headers=p.headers).json()
    assert [(lay["layout"], lay["complete"]) for lay in rest["layouts"]] == [("room", True)]
    # a study without options keeps the paper's plan: corridor, then room
    other = srv.participant(srv.study("default")["id"])
    with session_scope(srv.settings.db_url) as db:
        pr = load_demo_progress(db, db.get(Participant, other.id))
        assert pr.plan.layouts == DEMO_LAYOUTS and pr.demos_total == 24
        assert pr.current == ("corridor", 0)
    rest = srv.client.get(f"{API}/participants/{other.id}/progress", headers=other.headers)
    assert [lay["layout"] for lay in rest.json()["layouts"]] == ["corridor", "room"]


def test_a_room_only_study_refuses_a_corridor_stroke(srv: Server) -> None:
    """A stroke in a layout the study did not choose is a 422 naming the study's layouts, and
    nothing is stored; a study without a choice takes both."""
    from demos.personas import persona_strokes

    corridor = persona_strokes("front-curve", "corridor")[0]
    study = srv.study("room only, REST")
    choose(srv, study["id"], layouts=["room"])
    p = srv.participant(study["id"])
    r = srv.client.post(f"{API}/participants/{p.id}/demonstrations",
                        json=corridor.model_dump(), headers=p.headers)
    assert r.status_code == 422, r.text
    assert r.json()["detail"] == ("layout: this study collects demonstrations in room only, "
                                  "not 'corridor'")
    assert srv.client.get(f"{API}/participants/{p.id}/demonstrations",
                          headers=p.headers).json() == []
    assert srv.demo(p, srv.strokes[0])["layout"] == "room"
    other = srv.participant(srv.study("default, REST")["id"])
    assert srv.demo(other, corridor)["layout"] == "corridor"


def test_a_counterbalanced_room_only_study_balances_over_the_room(srv: Server) -> None:
    study = srv.study("room, balanced", scene_order="counterbalanced")
    choose(srv, study["id"], layouts=["room"])
    people = [srv.participant(study["id"]) for _ in range(4)]
    with session_scope(srv.settings.db_url) as db:
        orders = [load_demo_progress(db, db.get(Participant, p.id), record=True).steps
                  for p in people]
    assert all({lay for lay, _ in o} == {"room"} and len(o) == 4 for o in orders)
    assert len(set(orders)) == 4  # the room's balanced Latin square, one row each
    places = Counter((pair, o.index(pair)) for o in orders for pair in o)
    assert len(places) == 16 and set(places.values()) == {1}  # each pair in each place once


def finished_rows(srv: Server, participant_id: int) -> list[StudySession]:
    with session_scope(srv.settings.db_url) as db:
        return list(db.scalars(select(StudySession).where(
            StudySession.participant_id == participant_id, StudySession.kind == "evaluation",
            StudySession.ended_at.is_not(None))))


def test_a_room_only_evaluation_with_no_questionnaire(srv: Server) -> None:
    """Only the room's policy is needed; 3 conditions x 1 layout x 4 pairs episodes; no
    questionnaire chosen for the evaluation: its last episode ends the session, and the
    thank-you screen does not speak of answers."""
    from server.dashboard import overview

    study = srv.study("room evaluation")
    choose(srv, study["id"], layouts=["room"], questionnaires=["demo_interface"])
    p = srv.participant(study["id"])
    ids = install(srv.settings, p.id, preset="paper", layouts=("room",))
    with session_scope(srv.settings.db_url) as db:
        row = overview.grid(db, db.get(Participant, p.id).study)[1][0]
        assert row.can_prepare  # a policy in every layout the study evaluates
    bad = srv.client.post(f"{API}/participants/{p.id}/evaluation",
                          json={"policy_ids": {"corridor": ids["room"]}}, headers=srv.exp)
    assert bad.status_code == 422 and "the evaluation shows room" in bad.json()["detail"]
    r = srv.client.post(f"{API}/participants/{p.id}/evaluation", json={}, headers=srv.exp)
    assert r.status_code == 202, r.text
    ev = r.json()
    assert ev["policy_ids"] == ids and ev["steps_total"] == 12
    assert evaluation.compute_episodes(srv.settings, ev["id"]) == "ready"
    with session_scope(srv.settings.db_url) as db:
        stored = db.scalars(select(EvaluationEpisode).where(
            EvaluationEpisode.evaluation_id == ev["id"])).all()
        assert sorted((e.condition, e.layout, e.scenario) for e in stored) == sorted(
            (c, "room", k) for c in ev["order"] for k in ROOM_PAIRS)
        e = evaluation.get_evaluation(db, db.get(Participant, p.id))
        plan = evaluation.plan_of(e)
        assert [s.kind for s in plan.steps] == ["episode"] * 12
        row = overview.grid(db, db.get(Participant, p.id).study)[1][0]
        assert row.evaluation.total == 12 and not row.can_prepare
        scene = EvaluationSession(None, srv.settings.db_url, p.id)  # its texts, no client
        scene.labels = dict(e.labels)
        texts = [scene._progress_text(s, plan) for s in plan.episodes_of(ev["order"][1])]
        assert [t.split("  \n")[0].split(", ")[1] for t in texts] == [
            f"situation {k} of 4" for k in range(1, 5)]
        assert "in a room." in intro_text(plan) and "corridor" not in intro_text(plan)
        assert "questions" not in intro_text(plan)
        assert thanks_text(plan) == THANKS_WATCHED and "answers" not in THANKS_WATCHED
        sid = evaluation.start_session(db, ev=e)
        for at in range(12):
            assert evaluation.advance(db, ev=e, at=at) == at + 1
        assert e.finished_at is not None  # no questionnaire left: the session is over
    assert [s.id for s in finished_rows(srv, p.id)] == [sid]
    mine = srv.client.get(f"{API}/participants/{p.id}/evaluation", headers=p.headers).json()
    assert mine["finished"] and mine["steps_done"] == mine["steps_total"] == 12


def test_an_evaluation_asks_only_the_chosen_questionnaires(srv: Server) -> None:
    """The closing questionnaire chosen, not the per-robot one: no survey after a robot's
    episodes; the answers given are thanked for. A study without options asks both."""
    study = srv.study("final questions only")
    choose(srv, study["id"], layouts=["room"],
           questionnaires=["demo_interface", "personalisation_importance"])
    p = srv.participant(study["id"])
    install(srv.settings, p.id, preset="paper", layouts=("room",))
    r = srv.client.post(f"{API}/participants/{p.id}/evaluation", json={}, headers=srv.exp)
    assert r.status_code == 202 and r.json()["steps_total"] == 13, r.text
    from server.errors import Conflict

    with session_scope(srv.settings.db_url) as db:
        e = evaluation.get_evaluation(db, db.get(Participant, p.id))
        plan = evaluation.plan_of(e)
        assert [s.kind for s in plan.steps] == ["episode"] * 12 + ["final"]
        assert "questions" not in intro_text(plan) and thanks_text(plan) == THANKS
        for at in range(12):
            evaluation.advance(db, ev=e, at=at)
        assert e.finished_at is None and e.cursor == 12
        with pytest.raises(Conflict):  # no per-robot survey to answer
            evaluation.submit_rating(db, ev=e, at=11, answers={"q1_comfort": 4})
        final = {"prefer_personalised": 4, "accept_longer_paths": 3, "shortest_path_first": 2}
        rating = evaluation.submit_rating(db, ev=e, at=12, answers=final)
        assert rating.questionnaire == "personalisation_importance" and e.finished_at
    # a study without options: 24 episodes, a survey after each robot's 8, the final one
    other = srv.participant(srv.study("defaults")["id"])
    install(srv.settings, other.id, preset="paper")
    r = srv.client.post(f"{API}/participants/{other.id}/evaluation", json={}, headers=srv.exp)
    assert r.status_code == 202 and r.json()["steps_total"] == 28, r.text
    with session_scope(srv.settings.db_url) as db:
        plan = evaluation.plan_of(evaluation.get_evaluation(db, db.get(Participant, other.id)))
        assert Counter(s.kind for s in plan.steps) == {"episode": 24, "survey": 3, "final": 1}
        assert plan.situation(plan.episodes[7]) == (8, 8)
        assert "in a corridor and in a room" in intro_text(plan)
        assert "three questions" in intro_text(plan) and thanks_text(plan) == THANKS


def test_the_default_consent_text_tells_the_study_s_plan() -> None:
    """A study without its own consent text gets the default, true to its plan: a room-only
    study without the closing questionnaire is told of a room, 4 situations and no questions."""
    from server.scene.screens import CONSENT_TEXT, consent_text

    assert "the floor of a corridor and of a room." in CONSENT_TEXT
    assert "8 situations and answer three short questions at the end." in CONSENT_TEXT
    assert "your drawings and answers" in CONSENT_TEXT
    room = consent_text(("room",), questions=False)
    assert "the floor of a room." in room and "corridor" not in room
    assert "4 situations." in room and "questions" not in room
    assert "your drawings under" in room and "answers" not in room
