"""The demonstration session's pair order (fixed or counterbalanced, recorded per participant),
the study's questionnaire choice in the scene's progress, and the invite lifetime at the scene's
door (issue 18 items 4, 5, 9). The browser side is in tests/browser/test_scene_*.py."""

from __future__ import annotations

import itertools
from collections import Counter
from datetime import timedelta
from pathlib import Path

import pytest
from sqlalchemy import select

from server.db import session_scope
from server.models import Experimenter, Participant, Study
from server.models.core import utcnow
from server.models.scene_order import ParticipantSceneOrder, StudySceneOrder
from server.scene import SceneServer
from server.scene.demo_progress import load_demo_progress
from server.scene.order import balanced_latin_square, pair_order, recorded_order
from server.services import accounts, membership
from sim.layout import get_layout
from tests.server.conftest import API, EXP_USER, make_server


@pytest.fixture
def srv(tmp_path: Path):
    s = make_server(tmp_path / "data", [])
    yield s
    s.client.close()


@pytest.mark.parametrize("n", [2, 3, 4, 5])
def test_the_balanced_latin_square_balances_positions_and_carry_over(n: int) -> None:
    rows = balanced_latin_square(n)
    assert len(rows) == (n if n % 2 == 0 else 2 * n)
    assert all(sorted(r) == list(range(n)) for r in rows)
    per_position = {Counter(r[i] for r in rows)[x] for i in range(n) for x in range(n)}
    assert per_position == {len(rows) // n}  # each item in each position equally often
    pairs = Counter((a, b) for r in rows for a, b in itertools.pairwise(r))
    assert len(pairs) == n * (n - 1) and len(set(pairs.values())) == 1  # every X before Y


def test_pair_orders_fixed_and_counterbalanced_over_a_block() -> None:
    file_order = tuple((name, s.id) for name in ("corridor", "room")
                       for s in get_layout(name).scenarios)
    assert all(pair_order("fixed", r) == file_order for r in range(5))
    block = [pair_order("counterbalanced", r) for r in range(8)]
    assert all(sorted(o) == sorted(file_order) for o in block)
    assert len(set(block)) == 8  # 2 layout orders x 4 pair orders, each once
    assert Counter(o[0][0] for o in block) == {"corridor": 4, "room": 4}
    for layout in ("corridor", "room"):  # each pair in each place of its layout twice
        places = Counter((s, [x for x in o if x[0] == layout].index(s))
                         for o in block for s in o if s[0] == layout)
        assert set(places.values()) == {2} and len(places) == 16
    with pytest.raises(ValueError):
        pair_order("shuffled", 0)


def test_rest_studies_carry_the_scene_order(srv) -> None:
    assert srv.study("default")["scene_order"] == "fixed"
    made = srv.study("balanced", scene_order="counterbalanced")
    assert made["scene_order"] == "counterbalanced"
    got = srv.client.get(f"{API}/studies/{made['id']}", headers=srv.exp).json()
    assert got["scene_order"] == "counterbalanced"
    r = srv.client.post(f"{API}/studies", json={"name": "bad", "scene_order": "random"},
                        headers=srv.exp)
    assert r.status_code == 422 and "scene_order" in r.text
    old = srv.study("from before")
    with session_scope(srv.settings.db_url) as db:  # a study from before 0011: no row -> fixed
        db.delete(db.scalar(select(StudySceneOrder).where(
            StudySceneOrder.study_id == old["id"])))
        db.commit()
    r = srv.client.get(f"{API}/studies/{old['id']}", headers=srv.exp)
    assert r.status_code == 200 and r.json()["scene_order"] == "fixed", r.text


def test_the_order_shown_is_recorded_and_followed(srv) -> None:
    study = srv.study("recorded", scene_order="counterbalanced")
    ps = [srv.participant(study["id"]) for _ in range(6)]
    with session_scope(srv.settings.db_url) as db:
        p5 = db.get(Participant, ps[5].id)
        assert load_demo_progress(db, p5).current == pair_order("counterbalanced", 5)[0]
        assert recorded_order(db, p5.id) is None  # nothing shown yet, nothing recorded
        pr = load_demo_progress(db, p5, record=True)
        row = recorded_order(db, p5.id)
        assert (row.design, row.rank) == ("counterbalanced", 5)
        assert [tuple(s) for s in row.steps] == list(pair_order("counterbalanced", 5))
        assert pr.current == ("room", pair_order("counterbalanced", 5)[0][1])  # room first
        assert pr.label().startswith("room, pair 1 of 4, demo 1 of 3")
        # the study's design changes later: a participant already shown a pair keeps theirs
        db.scalar(select(StudySceneOrder).where(
            StudySceneOrder.study_id == study["id"])).design = "fixed"
        db.commit()
        assert load_demo_progress(db, p5, record=True).order == pair_order("counterbalanced", 5)
        assert load_demo_progress(db, db.get(Participant, ps[4].id)).current == ("corridor", 0)
    srv.client.delete(f"{API}/participants/{ps[5].id}", headers=srv.exp)  # withdrawal
    with session_scope(srv.settings.db_url) as db:
        assert db.scalar(select(ParticipantSceneOrder).where(
            ParticipantSceneOrder.participant_id == ps[5].id)) is None


def test_a_study_without_the_demo_questionnaire_is_done_after_the_demos(srv) -> None:
    study = srv.study("no closing questions")
    p = srv.participant(study["id"])
    with session_scope(srv.settings.db_url) as db:
        assert load_demo_progress(db, db.get(Participant, p.id)).ask_questionnaire
        alice = db.scalar(select(Experimenter).where(Experimenter.username == EXP_USER))
        membership.set_options(db, by=alice, study_id=study["id"],
                               condition_order="counterbalanced", layouts=["corridor", "room"],
                               consent_text="Our own consent.", questionnaires=["evaluation"])
        pr = load_demo_progress(db, db.get(Participant, p.id))
        assert not pr.ask_questionnaire and pr.questionnaire_done
        assert pr.current == ("corridor", 0) and not pr.finished  # the demos still to do


def test_the_scene_refuses_an_expired_invite_and_its_session_keys(srv) -> None:
    study = srv.study("expiring")
    p = srv.participant(study["id"])
    scene = SceneServer(srv.settings, port=0)  # not started: identification only
    key = scene.keys.issue(p.id)
    assert scene.live_participant(token=p.token) == p.id
    assert scene.live_participant(key=key) == p.id
    with session_scope(srv.settings.db_url) as db:
        accounts.set_invite_lifetime(db, study=db.get(Study, study["id"]), days=2.0,
                                     actor="test")
        row = db.get(Participant, p.id)
        row.created_at = utcnow() - timedelta(days=2, minutes=1)
        db.commit()
        assert accounts.invite_expires_at(db, participant=row, settings=srv.settings) < utcnow()
    assert scene.live_participant(token=p.token) is None
    assert scene.live_participant(key=key) is None  # a key never outlives its invite
    assert scene.live_participant(token="not-a-token-at-all") is None
