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


def version_2_blob(blob: bytes) -> bytes:
    """The same demo as a blob of version 2 (``next_obs`` stored whole)."""
    stored = unpack_demo(blob)
    t = stored.transitions
    buf = io.BytesIO()
    np.savez_compressed(buf, obs=t.obs, action=t.action, reward=t.reward, next_obs=t.next_obs,
                        terminated=t.terminated, execution=stored.execution, path=stored.path,
                        goal=stored.goal, version=np.array(2, np.int8))
    return buf.getvalue()


def version_1_blob(blob: bytes) -> bytes:
    """The same demo as a blob written before the executed path was stored."""
    t = unpack_demo(blob)
    old = {"obs": t.transitions.obs, "action": t.transitions.action,
           "reward": t.transitions.reward, "next_obs": t.transitions.next_obs,
           "terminated": t.transitions.terminated, "execution": t.execution}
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
    assert BLOB_VERSION == 3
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


def _same_bits(a: np.ndarray, b: np.ndarray) -> bool:
    a, b = np.asarray(a), np.asarray(b)
    return a.dtype == b.dtype and a.shape == b.shape and a.tobytes() == b.tobytes()


def test_a_blob_stores_next_obs_only_where_it_is_not_the_next_obs(submitted) -> None:
    """Version 3: the blob keeps ``next_obs`` only where it is not the next row's ``obs`` (the
    last transition of each execution), and reads back bit for bit. A version 2 row (whole
    ``next_obs``) reads as before, and the same demo's version 3 blob is under 60 % of it."""
    server, p, ids, processed = submitted
    with session_scope(server.settings.db_url) as db:
        blob = db.get(Demonstration, ids[0]).transitions
    with np.load(io.BytesIO(blob), allow_pickle=False) as z:
        assert "next_obs" not in z.files
        executions = len(np.unique(z["execution"]))
        assert len(z["next_obs_at"]) == executions == 16  # one row per execution's end
    stored = unpack_demo(blob)
    for got, want in zip(stored.transitions, processed[0].transitions, strict=True):
        assert _same_bits(got, want)
    old = version_2_blob(blob)
    assert len(blob) < 0.6 * len(old), (len(blob), len(old))
    for got, want in zip(unpack_demo(old).transitions, stored.transitions, strict=True):
        assert _same_bits(got, want)
    ds = set_of(server, p.id)  # training reads the stored rows: same arrays as processing
    assert _same_bits(ds.transitions.next_obs[: processed[0].transitions.size],
                      processed[0].transitions.next_obs)


def test_next_obs_that_is_not_the_next_obs_anywhere_is_kept_exactly() -> None:
    """Rows whose ``next_obs`` differs from the next ``obs`` (in one bit, by NaN or -0.0, or
    wholly) are stored as they are; a blob of one transition too."""
    from demos.transitions import Transitions
    from server.services.demos import pack_transitions

    rng = np.random.default_rng(7)
    obs = rng.normal(size=(9, 4)).astype(np.float32)
    nxt = np.vstack([obs[1:], rng.normal(size=(1, 4)).astype(np.float32)])
    nxt[2, 1] = np.nextafter(nxt[2, 1], np.float32(9))  # one bit
    obs[6, 0], nxt[5, 0] = np.float32(0.0), np.float32(-0.0)
    obs[4, 3] = nxt[3, 3] = np.float32("nan")  # the same NaN: equal bits, not stored
    nxt[7] = rng.normal(size=4)
    for rows in (obs.shape[0], 1):
        t = Transitions(obs[:rows], rng.normal(size=(rows, 2)).astype(np.float32),
                        np.zeros(rows, np.float32), nxt[:rows], np.zeros(rows, bool))

        class Demo:  # what pack_transitions reads of a processed demo
            transitions = t
            execution = np.zeros(rows, np.int8)
            path, goal = np.zeros((2, 3)), np.zeros(2)
        blob = pack_transitions(Demo)
        with np.load(io.BytesIO(blob), allow_pickle=False) as z:
            at = list(z["next_obs_at"])
        assert at == ([2, 5, 7, 8] if rows > 1 else [0])
        back = unpack_demo(blob).transitions
        assert _same_bits(back.next_obs, t.next_obs) and _same_bits(back.obs, t.obs)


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
