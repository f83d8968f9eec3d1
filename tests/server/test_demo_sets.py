"""Demo sets from the server carry each demonstration's executed path and goal (blob version
2), so fidelity never reprocesses strokes; rows stored before then fall back to reprocessing."""

from __future__ import annotations

import io

import numpy as np
import pytest

import demos.demoset as demoset
from demos.demoset import load_demoset
from demos.processing import process_stroke
from server.db import session_scope
from server.models import Demonstration, Participant
from server.services.demos import BLOB_VERSION, demo_set, unpack_demo


def version_1_blob(blob: bytes) -> bytes:
    """The same demo as a blob written before the executed path was stored."""
    with np.load(io.BytesIO(blob), allow_pickle=False) as z:
        old = {k: z[k] for k in ("obs", "action", "reward", "next_obs", "terminated",
                                 "execution")}
    buf = io.BytesIO()
    np.savez_compressed(buf, **old)
    return buf.getvalue()


@pytest.fixture
def submitted(server):
    """A participant with two demonstrations submitted over the API; their processed form."""
    p = server.participant(server.study()["id"])
    strokes = server.strokes[:2]
    ids = [server.demo(p, s)["id"] for s in strokes]
    return server, p, ids, [process_stroke(s) for s in strokes]


def set_of(server, participant_id: int):
    with session_scope(server.settings.db_url) as db:
        return demo_set(db, participant=db.get(Participant, participant_id), layout="room")


def test_submitted_demos_store_their_executed_path_and_goal(submitted, monkeypatch,
                                                            tmp_path) -> None:
    server, p, ids, processed = submitted
    with session_scope(server.settings.db_url) as db:
        stored = unpack_demo(db.get(Demonstration, ids[0]).transitions)
    np.testing.assert_array_equal(stored.path, processed[0].path)
    np.testing.assert_array_equal(stored.goal, processed[0].goal)
    assert BLOB_VERSION == 2
    ds = set_of(server, p.id)
    assert ds.paths is not None and len(ds.paths) == 2
    monkeypatch.setattr(demoset, "process_stroke", lambda s: pytest.fail("reprocessed"))
    executed = ds.executed()  # from the stored paths, no processing
    for e, d in zip(executed, processed, strict=True):
        np.testing.assert_array_equal(e.path, d.path)
        np.testing.assert_array_equal(e.goal, d.goal)
        assert e.min_human_distance_m == pytest.approx(d.summary.min_human_distance_m)
    again = load_demoset(ds.save(tmp_path / "demos.npz"))  # what a training directory keeps
    np.testing.assert_array_equal(np.concatenate(again.paths), np.concatenate(ds.paths))
    np.testing.assert_array_equal(again.goals, ds.goals)


def test_a_row_stored_before_the_paths_falls_back_to_reprocessing(submitted) -> None:
    server, p, ids, processed = submitted
    with session_scope(server.settings.db_url) as db:
        row = db.get(Demonstration, ids[1])
        row.transitions = version_1_blob(row.transitions)
    with session_scope(server.settings.db_url) as db:
        old = unpack_demo(db.get(Demonstration, ids[1]).transitions)
    assert old.path is None and old.goal is None and old.transitions.size > 0
    ds = set_of(server, p.id)
    assert ds.paths is None and ds.goals is None  # one old row: no stored paths for the set
    assert ds.transitions.size == sum(d.transitions.size for d in processed)
    for e, d in zip(ds.executed(), processed, strict=True):  # processed again, same result
        np.testing.assert_allclose(e.path, d.path)
        np.testing.assert_allclose(e.goal, d.goal)


# -- the layout's content hash (issue 12: a changed layout file is never mixed with the old) ----
def test_demonstrations_record_their_layout_hash_and_training_refuses_another(submitted) -> None:
    from sim.layout import layout_hash

    server, p, ids, _ = submitted
    api = "/api/v1"
    listed = server.client.get(f"{api}/participants/{p.id}/demonstrations",
                               headers=server.exp).json()
    assert {d["layout_hash"] for d in listed} == {layout_hash("room")}
    assert len(set_of(server, p.id).strokes) == 2
    # one of them processed in another version of the room file: the job is refused at once
    with session_scope(server.settings.db_url) as db:
        db.get(Demonstration, ids[1]).layout_hash = "0" * 64
        db.commit()
    r = server.client.post(f"{api}/participants/{p.id}/training-jobs", json={"layout": "room"},
                           headers=server.exp)
    assert r.status_code == 422, r.text
    assert f"demonstration(s) {ids[1]} " in r.text and "another version of layout" in r.text
    # a row from before hashes were recorded is trained on as it is
    with session_scope(server.settings.db_url) as db:
        db.get(Demonstration, ids[1]).layout_hash = None
        db.commit()
    assert len(set_of(server, p.id).strokes) == 2
