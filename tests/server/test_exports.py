"""Study exports: answers long and wide, demonstrations, Minari; withdrawal respected."""

from __future__ import annotations

import io
import json
import os
import zipfile
from pathlib import Path

import gymnasium as gym
import pandas as pd
import pytest

import sim
from server.cli import main
from server.services import exports
from server.settings import get_settings
from study.descriptives import WIDE_NOTE
from study.tables import ANSWER_COLUMNS, NOT_RECORDED

API = "/api/v1"
EVAL = {"q1_comfort": 4, "q2_unpleasant_closeness": 2, "q3_preference_reflected": 5}


@pytest.fixture(scope="module")
def study(shared_server):
    """A study of three participants: Kestrel (2 demos, one discarded; rates the own policy
    twice) withdraws; Heron (1 demo) and Wren (no demo) stay."""
    srv = shared_server
    st = srv.study("exports")
    kestrel = srv.participant(st["id"], "Kestrel-01")
    heron = srv.participant(st["id"], "Heron-02")
    wren = srv.participant(st["id"], "Wren-03")
    for p in (kestrel, heron, wren):
        session = srv.session(p, "evaluation")
        for k, condition in enumerate(("own_policy", "dwa", "social_cost")):
            answers = {i: 1 + (s + k) % 5 for i, s in EVAL.items()}
            srv.survey(p, "evaluation", answers, condition=condition, session_id=session["id"])
        srv.survey(p, "evaluation", {i: 5 for i in EVAL}, condition="own_policy",
                   session_id=session["id"])  # a second rating of the own policy
    demos = {"kestrel": [srv.demo(kestrel, srv.strokes[0]), srv.demo(kestrel, srv.strokes[1])],
             "heron": [srv.demo(heron, srv.strokes[2])]}
    r = srv.client.patch(f"{API}/demonstrations/{demos['kestrel'][1]['id']}",
                         json={"kept": False}, headers=kestrel.headers)
    assert r.status_code == 200, r.text
    before = {name: srv.client.get(f"{API}/studies/{st['id']}/exports", headers=srv.exp).json()
              for name in ("all",)}
    r = srv.client.delete(f"{API}/participants/{kestrel.id}", headers=srv.exp)
    assert r.status_code == 204
    return {"srv": srv, "id": st["id"], "before": before["all"], "gone": kestrel.code,
            "stay": [heron.code, wren.code], "demos": demos}


def get(study, path: str, **params) -> object:
    r = study["srv"].client.get(f"{API}/studies/{study['id']}/{path}", params=params,
                                headers=study["srv"].exp)
    assert r.status_code == 200, r.text
    return r


def test_the_long_table_has_one_row_per_answer_with_every_column(study) -> None:
    body = get(study, "exports/answers-long", format="json").json()
    assert body["columns"] == list(ANSWER_COLUMNS)
    rows = body["rows"]
    assert len(rows) == 2 * 4 * 3  # 2 participants x 4 ratings x 3 items
    assert {r["participant"] for r in rows} == set(study["stay"])
    for r in rows:
        assert all(r[c] is None for c in NOT_RECORDED)  # not recorded yet
        assert r["session_kind"] == "evaluation" and r["time"]
    q2 = {r["polarity"] for r in rows if r["item"] == "q2_unpleasant_closeness"}
    assert q2 == {"reverse"} and {r["polarity"] for r in rows if r["item"] == "q1_comfort"} == {
        "positive"}
    assert "not recorded yet" in body["note"]


def test_the_wide_table_averages_repeated_ratings_and_says_so(study) -> None:
    text = get(study, "exports/answers-wide").text
    first, _, rest = text.partition("\r\n")
    assert first == f"# {WIDE_NOTE}"
    wide = pd.read_csv(io.StringIO(text), comment="#")
    assert list(wide["participant"]) == study["stay"]
    own = "evaluation/own_policy/q1_comfort"
    # the own policy was rated twice: q2 first 3, then 5; the cell is the mean, 4
    assert wide["evaluation/own_policy/q2_unpleasant_closeness"].tolist() == [4.0, 4.0]
    assert wide[f"{own}/n_ratings"].tolist() == [2, 2]
    assert "evaluation/dwa/q1_comfort/n_ratings" not in wide  # rated once: no count column


def test_demonstration_summaries(study) -> None:
    rows = get(study, "exports/demonstrations", format="json").json()["rows"]
    assert [r["participant"] for r in rows] == [study["stay"][0]]
    assert rows[0]["kept"] is True and rows[0]["n_executions"] == 16
    assert rows[0]["length_m"] > 0 and rows[0]["layout"] == "room"


def test_a_withdrawn_participant_is_in_no_export(study) -> None:
    gone = study["gone"]
    assert gone in json.dumps(study["before"])  # they were there before withdrawing
    for path in ("exports", "exports/answers-long", "exports/answers-wide",
                 "exports/demonstrations", "analysis"):
        assert gone not in get(study, path).text, path
    body = get(study, "exports/minari").content
    with zipfile.ZipFile(io.BytesIO(body)) as z:
        for name in z.namelist():
            assert gone.encode() not in z.read(name), name


def test_the_minari_export_loads_offline_with_the_env_spaces(study, tmp_path: Path,
                                                             monkeypatch) -> None:
    import minari

    body = get(study, "exports/minari").content
    zipfile.ZipFile(io.BytesIO(body)).extractall(tmp_path)
    leftovers = list((study["srv"].settings.data_dir / "tmp").glob("*"))
    assert leftovers == []  # built on request, nothing kept by the server
    monkeypatch.setenv("MINARI_DATASETS_PATH", str(tmp_path))
    ds_id = exports.dataset_id(study["id"], "room")
    ds = minari.load_dataset(ds_id)
    assert ds.total_episodes == 1 * 16  # Heron's one kept demo x 16 executions
    env = gym.make(sim.ENV_ID, layout="room")
    assert ds.observation_space == env.observation_space
    assert ds.action_space == env.action_space
    meta = list(ds.storage.get_episode_metadata(range(ds.total_episodes)))
    assert {m["participant"] for m in meta} == {study["stay"][0]}
    assert sorted(int(m["execution"]) for m in meta) == list(range(16))
    assert {m["layout_hash"] for m in meta} == {exports.layout_hash("room")}
    assert {int(m["scenario"]) for m in meta} == {study["srv"].strokes[2].scenario}
    ep = next(ds.iterate_episodes([0]))
    assert ep.observations.shape[0] == ep.actions.shape[0] + 1
    assert ep.terminations[-1] and not ep.truncations.any()
    recovered = ds.recover_environment()
    assert recovered.observation_space == env.observation_space
    obs, _ = recovered.reset(seed=0, options=ep_options(ds, 0))
    # the drawn path starts at the scenario's robot start, heading along the stroke: the
    # person is as far away, the bearings differ by the heading
    assert obs[0] == pytest.approx(ep.observations[0][0], abs=0.02)
    assert recovered.observation_space.contains(ep.observations[0])


def ep_options(ds, index: int) -> dict:
    meta = next(iter(ds.storage.get_episode_metadata([index])))
    return {"scenario": int(meta["options"]["scenario"])}


def test_the_cli_exports_csv_json_and_minari(study, tmp_path: Path, monkeypatch,
                                             capsys) -> None:
    settings = study["srv"].settings
    minari_path = os.environ.get("MINARI_DATASETS_PATH")
    monkeypatch.setenv("NAVSTUDY_DATA_DIR", str(settings.data_dir))
    get_settings.cache_clear()
    try:
        sid = str(study["id"])
        main(["export", "--study", sid, "--format", "csv", "--out", str(tmp_path / "csv")])
        assert sorted(p.name for p in (tmp_path / "csv").iterdir()) == [
            "answers-long.csv", "answers-wide.csv", "demonstrations.csv",
            "evaluation-episodes.csv"]
        main(["export", "--study", sid, "--format", "json", "--out", str(tmp_path / "s.json")])
        doc = json.loads((tmp_path / "s.json").read_text())
        assert set(doc["tables"]) == set(exports.TABLES)
        capsys.readouterr()
        main(["export", "--study", sid, "--format", "minari", "--out", str(tmp_path / "m"),
              "--json"])
        made = json.loads(capsys.readouterr().out)["datasets"]
        assert [(d["layout"], d["episodes"], d["demonstrations"]) for d in made] == [
            ("room", 16, 1)]
        with pytest.raises(SystemExit) as exit_:
            main(["export", "--study", sid, "--format", "minari", "--out", str(tmp_path / "m")])
        assert exit_.value.code == 2
        assert "already exists" in capsys.readouterr().err
        with pytest.raises(SystemExit):
            main(["export", "--study", "999", "--out", str(tmp_path / "x")])
        assert "study 999 not found" in capsys.readouterr().err
    finally:
        get_settings.cache_clear()
    assert os.environ.get("MINARI_DATASETS_PATH") == minari_path  # put back after the export


def test_bad_export_requests_are_named(study) -> None:
    srv = study["srv"]
    r = srv.client.get(f"{API}/studies/{study['id']}/exports/answers-tall", headers=srv.exp)
    assert r.status_code == 422 and "table" in r.json()["detail"]
    r = srv.client.get(f"{API}/studies/99999/exports/answers-long", headers=srv.exp)
    assert r.status_code == 404 and r.json()["detail"] == "study 99999 not found"
    empty = srv.study("no demonstrations")
    r = srv.client.get(f"{API}/studies/{empty['id']}/exports/minari", headers=srv.exp)
    assert r.status_code == 422 and "no kept demonstrations" in r.json()["detail"]
    p = srv.participant(empty["id"])
    r = srv.client.get(f"{API}/studies/{empty['id']}/exports", headers=p.headers)
    assert r.status_code == 403
