"""The lists that were missing (issue 19 item 11): jobs, policies, sessions, progress; paginated.

Before: ``GET /participants/{id}/training-jobs`` gave 405, and a job was found only by the id
its creation returned.
"""

from __future__ import annotations

import pytest

API = "/api/v1"
DEMO_INTERFACE_ANSWERS = {"comfortable_interaction": 4, "intuitive_drawing": 5,
                          "liked_environments": 3}


@pytest.fixture(scope="module")
def study(shared_server):
    """Two participants of one study, each with jobs, policies and sessions; a third study
    participant of another study (must never show)."""
    srv = shared_server
    s = srv.study("lists")
    a, b = srv.participant(s["id"]), srv.participant(s["id"])
    other = srv.participant(srv.study("lists other")["id"])
    ids: dict[str, dict[str, list[int]]] = {}
    for p, n in ((a, 3), (b, 1), (other, 1)):
        mine = ids[p.code + str(p.id)] = {"jobs": [], "policies": [], "sessions": []}
        for _ in range(n):
            mine["sessions"].append(srv.session(p)["id"])
        srv.demo(p)
        for _ in range(n):
            job = srv.job(p, overrides={"epochs": 2})
            mine["jobs"].append(job["id"])
            mine["policies"].append(srv.add_policy(p.id, job["id"]))
    return srv, s, a, b, other, ids


def _ids(r) -> list[int]:
    assert r.status_code == 200, r.text
    return [item["id"] for item in r.json()["items"]]


def test_a_participants_jobs_policies_and_sessions(study) -> None:
    srv, _, a, b, _, ids = study
    mine = ids[a.code + str(a.id)]
    for what, path in (("jobs", "training-jobs"), ("policies", "policies"),
                       ("sessions", "sessions")):
        for headers in (srv.exp, a.headers):  # the experimenter and the participant alike
            r = srv.client.get(f"{API}/participants/{a.id}/{path}", headers=headers)
            assert _ids(r) == mine[what], what
            assert r.json()["total"] == 3
        # another participant's token is refused
        r = srv.client.get(f"{API}/participants/{a.id}/{path}", headers=b.headers)
        assert r.status_code == 403, (path, r.text)
    job = srv.client.get(f"{API}/participants/{a.id}/training-jobs", headers=a.headers
                         ).json()["items"][0]
    assert job["progress"] == {"epoch": 0, "total": 2} and job["status"] == "queued"
    policy = srv.client.get(f"{API}/participants/{a.id}/policies", headers=a.headers
                            ).json()["items"][0]
    assert policy["job_id"] == mine["jobs"][0] and "onnx" in policy["files"]


def test_a_studys_jobs_and_policies(study) -> None:
    srv, s, a, b, other, ids = study
    for what, path in (("jobs", "training-jobs"), ("policies", "policies")):
        want = ids[a.code + str(a.id)][what] + ids[b.code + str(b.id)][what]
        r = srv.client.get(f"{API}/studies/{s['id']}/{path}", headers=srv.exp)
        assert _ids(r) == sorted(want)
        # a participant's token never lists a study
        assert srv.client.get(f"{API}/studies/{s['id']}/{path}",
                              headers=a.headers).status_code == 403
        assert srv.client.get(f"{API}/studies/987654/{path}",
                              headers=srv.exp).status_code == 404


def test_pages(study) -> None:
    srv, s, a, b, _, ids = study
    want = sorted(ids[a.code + str(a.id)]["jobs"] + ids[b.code + str(b.id)]["jobs"])
    url = f"{API}/studies/{s['id']}/training-jobs"
    pages = [srv.client.get(url, params={"limit": 3, "offset": o}, headers=srv.exp).json()
             for o in (0, 3)]
    assert [j["id"] for p in pages for j in p["items"]] == want
    assert [len(p["items"]) for p in pages] == [3, 1]
    assert all(p["total"] == 4 and p["limit"] == 3 for p in pages)
    assert [p["offset"] for p in pages] == [0, 3]
    past = srv.client.get(url, params={"offset": 10}, headers=srv.exp).json()
    assert past["items"] == [] and past["total"] == 4
    for bad in ({"limit": 0}, {"limit": 201}, {"offset": -1}, {"limit": "x"}):
        assert srv.client.get(url, params=bad, headers=srv.exp).status_code == 422, bad


def test_progress_summary(shared_server) -> None:
    srv = shared_server
    s = srv.study("progress", demos_per_scenario=3)
    p = srv.participant(s["id"])
    room = [st for st in srv.strokes if st.layout == "room"]
    by_scenario: dict[int, list] = {}
    for st in room:
        by_scenario.setdefault(st.scenario, []).append(st)
    first = sorted(by_scenario)[0]
    kept = [srv.demo(p, st) for st in (by_scenario[first] * 3)[:3]]
    extra = srv.demo(p, by_scenario[first][0])
    r = srv.client.patch(f"{API}/demonstrations/{extra['id']}", json={"kept": False},
                         headers=p.headers)
    assert r.status_code == 200
    srv.survey(p, "demo_interface", DEMO_INTERFACE_ANSWERS)
    r = srv.client.get(f"{API}/participants/{p.id}/progress", headers=p.headers)
    assert r.status_code == 200, r.text
    got = r.json()
    assert got["participant_id"] == p.id and got["demos_per_scenario"] == 3
    layouts = {lay["layout"]: lay for lay in got["layouts"]}
    assert list(layouts) == ["corridor", "room"]
    room_sc = {sc["scenario"]: sc for sc in layouts["room"]["scenarios"]}
    assert room_sc[first] == {"scenario": first, "kept": len(kept), "discarded": 1, "needed": 0}
    assert all(sc["kept"] == 0 and sc["needed"] == 3 for n, sc in room_sc.items() if n != first)
    assert len(room_sc) == 4 and not layouts["room"]["complete"]
    assert all(sc["kept"] == 0 for sc in layouts["corridor"]["scenarios"])
    assert got["questionnaires"] == [{"questionnaire": "demo_interface", "condition": None,
                                      "answers": len(DEMO_INTERFACE_ANSWERS)}]
    assert got["demographics"] is False
    other = srv.participant(s["id"])
    assert srv.client.get(f"{API}/participants/{p.id}/progress",
                          headers=other.headers).status_code == 403
