"""Demo sets on disk: DemoSet.from_demos, save (atomic .npz) and load_demoset."""

from __future__ import annotations

import json
import zipfile

import numpy as np
import pytest

from demos.demoset import FORMAT, VERSION, DemoSet, DemoSetError, load_demoset
from demos.processing import PROCESSING_VERSION, process_stroke
from demos.stroke import Stroke
from sim.layout import get_layout
from sim.sensing import obs_dim, observation_names

KEYS = {"obs", "action", "reward", "next_obs", "terminated", "demo", "execution", "strokes",
        "summaries", "executed_path", "executed_demo", "goal", "meta"}


def line_stroke(layout: str, scenario: int, x0: float, y0: float, x1: float, y1: float,
                v: float = 0.2, n: int = 40) -> Stroke:
    pts = np.column_stack([np.linspace(x0, x1, n), np.linspace(y0, y1, n), np.full(n, v)])
    return Stroke(layout=layout, scenario=scenario, points=[tuple(p) for p in pts.tolist()],
                  view="top")


@pytest.fixture(scope="module")
def room_demos():
    strokes = [line_stroke("room", 2, 0.6, 2.5, 2.0, 2.0),
               line_stroke("room", 2, 0.6, 2.5, 1.8, 2.9, v=0.15),
               line_stroke("room", 3, 0.6, 4.4, 2.0, 3.6, v=0.24)]
    return [process_stroke(s) for s in strokes]


@pytest.fixture(scope="module")
def corridor_demo():
    return process_stroke(line_stroke("corridor", 0, 0.6, 1.1, 2.0, 1.3))


@pytest.fixture()
def saved(tmp_path, room_demos):
    ds = DemoSet.from_demos(room_demos, participant="P07")
    return ds, ds.save(tmp_path / "sub" / "p07_room.npz")


def write_npz(path, **arrays):
    with open(path, "wb") as f:
        np.savez(f, **arrays)
    return path


def meta_of(**changes) -> np.ndarray:
    meta = {"format": FORMAT, "version": VERSION, "layout": "room", "participant": "",
            "processing_version": PROCESSING_VERSION, "obs_dim": 14, "n_demos": 0}
    meta.update(changes)
    return np.array(json.dumps(meta))


# -- from_demos -----------------------------------------------------------------------------
def test_from_demos_collects(room_demos):
    ds = DemoSet.from_demos(room_demos, participant="P07")
    sizes = [d.transitions.size for d in room_demos]
    assert ds.layout == "room" and ds.participant == "P07" and ds.n_demos == 3
    assert ds.transitions.size == sum(sizes)
    assert ds.demo.dtype == np.int32 and ds.execution.dtype == np.int8
    np.testing.assert_array_equal(ds.demo, np.repeat(np.arange(3), sizes))
    np.testing.assert_array_equal(ds.execution,
                                  np.concatenate([d.execution for d in room_demos]))
    np.testing.assert_array_equal(ds.transitions.obs,
                                  np.concatenate([d.transitions.obs for d in room_demos]))
    assert ds.strokes == [d.stroke for d in room_demos]
    assert ds.summaries == [d.summary.to_dict() for d in room_demos]
    assert ds.demos_of_scenario(2) == [0, 1] and ds.demos_of_scenario(3) == [2]
    assert ds.demos_of_scenario(0) == []
    assert ds.processing_version == PROCESSING_VERSION


def test_from_demos_empty_list():
    with pytest.raises(DemoSetError, match="needs at least one accepted demonstration"):
        DemoSet.from_demos([])


def test_from_demos_mixed_layouts(room_demos, corridor_demo):
    with pytest.raises(DemoSetError, match=r"holds one layout; got \['corridor', 'room'\]"):
        DemoSet.from_demos([room_demos[0], corridor_demo])


# -- save / load ----------------------------------------------------------------------------
def test_round_trip(saved):
    ds, path = saved
    assert path.name == "p07_room.npz" and path.is_file()
    back = load_demoset(path)
    assert back.layout == "room" and back.participant == "P07"
    assert back.n_demos == ds.n_demos == 3
    assert back.processing_version == PROCESSING_VERSION
    for name, a, b in zip(ds.transitions._fields, ds.transitions, back.transitions, strict=True):
        assert a.dtype == b.dtype, name
        np.testing.assert_array_equal(a, b, err_msg=name)
    np.testing.assert_array_equal(back.demo, ds.demo)
    np.testing.assert_array_equal(back.execution, ds.execution)
    assert back.demo.dtype == np.int32 and back.execution.dtype == np.int8
    assert back.strokes == ds.strokes
    assert back.strokes[0].view == "top"
    assert back.summaries == ds.summaries  # exact floats through JSON


def test_executed_paths_round_trip(saved, room_demos):
    """The unshifted execution's poses and goal of every stroke are stored, so fidelity is
    measured against what the policy learned from."""
    ds, path = saved
    back = load_demoset(path)
    for d, stored, e in zip(room_demos, back.paths, back.executed(), strict=True):
        np.testing.assert_array_equal(stored, d.path)
        np.testing.assert_array_equal(e.path, d.path)
        np.testing.assert_array_equal(e.goal, d.goal)
        assert e.stroke == d.stroke
        assert e.min_human_distance_m == d.summary.min_human_distance_m
    np.testing.assert_array_equal(back.goals, ds.goals)


def test_a_file_without_paths_still_loads_and_processes_its_strokes(saved, tmp_path):
    _, path = saved
    with np.load(path, allow_pickle=False) as z:
        older = {k: z[k] for k in z.files
                 if k not in ("executed_path", "executed_demo", "goal")}
    back = load_demoset(write_npz(tmp_path / "older.npz", **older))
    assert back.paths is None and back.goals is None
    for e, d in zip(back.executed(), load_demoset(path).executed(), strict=True):
        np.testing.assert_array_equal(e.path, d.path)  # the processing has not changed
    with pytest.raises(DemoSetError, match="without"):
        load_demoset(write_npz(tmp_path / "half.npz", **older,
                               executed_path=np.zeros((4, 3))))


def test_file_is_a_plain_npz(saved):
    ds, path = saved
    assert zipfile.is_zipfile(path)
    with np.load(path, allow_pickle=False) as z:
        assert set(z.files) == KEYS
        meta = json.loads(str(z["meta"]))
        assert z["obs"].shape == (ds.transitions.size, 14) and z["obs"].dtype == np.float32
        assert z["terminated"].dtype == bool
        assert [Stroke.model_validate_json(str(s)) for s in z["strokes"]] == ds.strokes
        assert z["summaries"].shape == (3,)
    layout = get_layout("room")
    assert meta == {"format": "navstudy-demoset", "version": 1, "layout": "room",
                    "layout_hash": layout.content_hash, "participant": "P07",
                    "processing_version": PROCESSING_VERSION,
                    "obs_dim": obs_dim(layout), "obs_names": observation_names(layout),
                    "n_demos": 3}


def test_save_is_atomic_no_leftover_tmp(saved, tmp_path):
    ds, path = saved
    ds.save(path)  # overwrite in place
    assert sorted(p.name for p in path.parent.iterdir()) == ["p07_room.npz"]
    assert not list(tmp_path.rglob("*.tmp"))
    assert load_demoset(path).n_demos == 3


def test_failed_save_leaves_no_tmp(saved):
    ds, path = saved
    target = path.parent / "a_directory.npz"
    target.mkdir()
    with pytest.raises(OSError):
        ds.save(target)
    assert not list(path.parent.glob("*.tmp"))


# -- load errors ----------------------------------------------------------------------------
def test_load_missing_file(tmp_path):
    with pytest.raises(DemoSetError, match="does not exist"):
        load_demoset(tmp_path / "nope.npz")


def test_load_directory(tmp_path):
    with pytest.raises(DemoSetError, match="does not exist"):
        load_demoset(tmp_path)


def test_load_not_an_npz(tmp_path):
    path = tmp_path / "notes.npz"
    path.write_text("participant notes, not a demo set\n")
    with pytest.raises(DemoSetError, match=r"is not a demo set \(\.npz\)"):
        load_demoset(path)


def test_load_npz_without_meta(tmp_path):
    path = write_npz(tmp_path / "bare.npz", obs=np.zeros((2, 14), np.float32))
    with pytest.raises(DemoSetError, match="is not a navstudy-demoset file \\(no meta\\)"):
        load_demoset(path)


def test_load_meta_not_json(tmp_path):
    path = write_npz(tmp_path / "badmeta.npz", meta=np.array("{not json"))
    with pytest.raises(DemoSetError, match="no meta"):
        load_demoset(path)


@pytest.mark.parametrize("changes, got", [
    ({"version": 2}, "got navstudy-demoset version 2"),
    ({"format": "other-tool"}, "got other-tool version 1"),
    ({"format": None, "version": None}, "got None version None"),
])
def test_load_wrong_format_or_version(saved, tmp_path, changes, got):
    _, good = saved
    with np.load(good) as z:
        arrays = {k: z[k] for k in z.files}
    meta = json.loads(str(arrays["meta"]))
    meta.update(changes)
    arrays["meta"] = np.array(json.dumps(meta))
    path = write_npz(tmp_path / "other.npz", **arrays)
    with pytest.raises(DemoSetError, match="expected navstudy-demoset version 1") as info:
        load_demoset(path)
    assert got in str(info.value)


def test_load_inconsistent_lengths(saved, tmp_path):
    _, good = saved
    with np.load(good) as z:
        arrays = {k: z[k] for k in z.files}
    arrays["demo"] = arrays["demo"][:-1]
    path = write_npz(tmp_path / "short.npz", **arrays)
    with pytest.raises(DemoSetError, match="per-transition arrays have different lengths"):
        load_demoset(path)


def test_load_wrong_observation_size(saved, tmp_path):
    _, good = saved
    with np.load(good) as z:
        arrays = {k: z[k] for k in z.files}
    arrays["meta"] = meta_of(layout="corridor")  # corridor observations are 12 wide
    path = write_npz(tmp_path / "wrongdim.npz", **arrays)
    with pytest.raises(DemoSetError, match=r"observations must be \(T, 12\)"):
        load_demoset(path)


# Bugs: these files make load_demoset raise something other than DemoSetError.
def test_load_truncated_npz(saved, tmp_path):
    _, good = saved
    path = tmp_path / "cut.npz"
    path.write_bytes(good.read_bytes()[:200])
    with pytest.raises(DemoSetError):
        load_demoset(path)


def test_load_npy_named_npz(tmp_path):
    path = tmp_path / "array.npz"
    with open(path, "wb") as f:
        np.save(f, np.zeros(3))
    with pytest.raises(DemoSetError):
        load_demoset(path)


def test_load_meta_without_arrays(tmp_path):
    path = write_npz(tmp_path / "metaonly.npz", meta=meta_of())
    with pytest.raises(DemoSetError):
        load_demoset(path)


def test_load_meta_not_an_object(tmp_path):
    path = write_npz(tmp_path / "metalist.npz", meta=np.array("[1, 2]"))
    with pytest.raises(DemoSetError):
        load_demoset(path)


def test_load_unknown_layout(saved, tmp_path):
    _, good = saved
    with np.load(good) as z:
        arrays = {k: z[k] for k in z.files}
    arrays["meta"] = meta_of(layout="garage")
    path = write_npz(tmp_path / "garage.npz", **arrays)
    with pytest.raises(DemoSetError):
        load_demoset(path)


def _rewrite_meta(path, **changes) -> None:
    with np.load(path, allow_pickle=False) as z:
        data = {k: z[k] for k in z.files}
    meta = json.loads(str(data["meta"]))
    meta.update(changes)
    for key in [k for k, v in changes.items() if v is None]:
        del meta[key]
    data["meta"] = np.array(json.dumps(meta))
    np.savez_compressed(path, **data)


def test_the_layout_hash_is_stored_and_checked(saved):
    _, saved = saved
    meta = json.loads(str(np.load(saved, allow_pickle=False)["meta"]))
    assert meta["layout_hash"] == get_layout("room").content_hash
    _rewrite_meta(saved, layout_hash="0" * 64)
    with pytest.raises(DemoSetError, match="another version of layout 'room'"):
        load_demoset(saved)


def test_a_demo_set_from_before_layout_hashes_still_loads(saved):
    _, saved = saved
    _rewrite_meta(saved, layout_hash=None)
    assert load_demoset(saved).n_demos > 0
