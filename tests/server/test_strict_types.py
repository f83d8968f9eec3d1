"""Strict JSON types at the request (issue 19 item 13): refused with 422, nothing stored.

``"scenario": true`` was stored as scenario 1 and ``"0.2"`` passed as a speed; training
overrides took an unknown device and ``epochs=10**18`` with a 202, and the job failed later.
"""

from __future__ import annotations

import json

import pytest

from server.models import Demonstration, TrainingJob

API = "/api/v1"
# the checks do not depend on the database: SQLite only
pytestmark = pytest.mark.parametrize("shared_server", ["sqlite"], indirect=True)


@pytest.fixture(scope="module")
def one(shared_server):
    study = shared_server.study("strict")
    p = shared_server.participant(study["id"])
    demo = shared_server.demo(p)
    return shared_server, study, p, demo


def _stroke(server, **change) -> dict:
    body = server.strokes[0].model_dump()
    body.update(change)
    return body


@pytest.mark.parametrize("change, field", [
    ({"scenario": True}, "scenario"),
    ({"scenario": "1"}, "scenario"),
    ({"scenario": 1.0}, "scenario"),
    ({"layout": 7}, "layout"),
])
def test_stroke_fields_of_the_wrong_json_type_are_422(one, change, field) -> None:
    server, _, p, _ = one
    before = server.count(Demonstration, participant_id=p.id)
    r = server.client.post(f"{API}/participants/{p.id}/demonstrations",
                           json=_stroke(server, **change), headers=p.headers)
    assert r.status_code == 422, r.text
    assert field in r.json()["detail"]
    assert server.count(Demonstration, participant_id=p.id) == before


@pytest.mark.parametrize("bad", ["0.2", True, None])
def test_stroke_points_must_be_json_numbers(one, bad) -> None:
    server, _, p, _ = one
    points = [list(pt) for pt in server.strokes[0].points]
    points[2][2] = bad
    r = server.client.post(f"{API}/participants/{p.id}/demonstrations",
                           json=_stroke(server, points=points), headers=p.headers)
    assert r.status_code == 422, r.text
    assert "points" in r.json()["detail"]


def test_stroke_points_must_be_finite(one) -> None:
    server, _, p, _ = one
    points = [list(pt) for pt in server.strokes[0].points]
    for bad in (float("nan"), float("inf")):
        points[1][0] = bad
        body = json.dumps(_stroke(server, points=points))  # NaN, Infinity: Python's JSON
        r = server.client.post(f"{API}/participants/{p.id}/demonstrations", content=body,
                               headers={**p.headers, "Content-Type": "application/json"})
        assert r.status_code == 422, r.text
        assert "finite" in r.json()["detail"]


def test_integers_as_json_numbers_still_pass(one) -> None:
    """A whole-number coordinate written as ``1`` is a number: accepted."""
    server, _, p, _ = one
    points = [[float(x), float(y), s] for x, y, s in server.strokes[0].points]
    points[0][0] = round(points[0][0])
    r = server.client.post(f"{API}/participants/{p.id}/demonstrations",
                           json=_stroke(server, points=points), headers=p.headers)
    assert r.status_code in (201, 422), r.text
    if r.status_code == 422:  # the moved point may make the stroke unusable: never a type error
        assert "valid number" not in r.json()["detail"]


def test_keep_must_be_a_json_boolean(one) -> None:
    server, _, p, demo = one
    for bad in ("false", 0, "no"):
        r = server.client.patch(f"{API}/demonstrations/{demo['id']}", json={"kept": bad},
                                headers=p.headers)
        assert r.status_code == 422, (bad, r.text)
    r = server.client.patch(f"{API}/demonstrations/{demo['id']}", json={"kept": True},
                            headers=p.headers)
    assert r.status_code == 200 and r.json()["kept"] is True


def test_study_counts_must_be_integers(one) -> None:
    server, *_ = one
    for bad in ("4", True, 4.0):
        r = server.client.post(f"{API}/studies", json={"name": f"s {bad!r}",
                                                       "demos_per_scenario": bad},
                               headers=server.exp)
        assert r.status_code == 422, (bad, r.text)


@pytest.mark.parametrize("overrides, words", [
    ('{"actor_lr": NaN}', "finite"),
    ('{"critic_lr": Infinity}', "finite"),
    ('{"env": {"p_env": -Infinity}}', "finite"),
    ('{"device": "tpu9"}', "device"),
    ('{"device": 3}', "device"),
    ('{"epochs": 1000000000000000000}', "epochs"),
    ('{"steps_per_epoch": 100000000}', "steps_per_epoch"),
    ('{"epochs": "3"}', "epochs"),
    ('{"epochs": true}', "epochs"),
])
def test_training_overrides_are_refused_at_the_request(one, overrides, words) -> None:
    server, _, p, _ = one
    before = server.count(TrainingJob, participant_id=p.id)
    r = server.client.post(f"{API}/participants/{p.id}/training-jobs",
                           content=f'{{"layout": "room", "overrides": {overrides}}}',
                           headers={**server.exp, "Content-Type": "application/json"})
    assert r.status_code == 422, r.text
    assert words in r.json()["detail"]
    assert server.count(TrainingJob, participant_id=p.id) == before


def test_sane_overrides_are_queued(one) -> None:
    server, _, p, _ = one
    job = server.job(p, overrides={"epochs": 2, "device": "cuda:0", "actor_lr": 1e-4})
    assert job["progress"]["total"] == 2
