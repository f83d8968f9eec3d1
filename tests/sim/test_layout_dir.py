"""Layouts as data: a file in NAVSTUDY_LAYOUT_DIR appears everywhere, with a content hash."""

from __future__ import annotations

import json
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from sim.env import NavEnv
from sim.layout import LAYOUT_DIR_ENV, LayoutError, get_layout, layout_hash, layout_names

HALL = Path(__file__).resolve().parents[2] / "docs" / "layouts" / "hall.json"
NAVSTUDY = str(Path(sys.executable).parent / "navstudy")


@pytest.fixture
def layout_dir(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Path:
    d = tmp_path / "layouts"
    d.mkdir()
    shutil.copy(HALL, d / "hall.json")
    monkeypatch.setenv(LAYOUT_DIR_ENV, str(d))
    return d


def test_a_dropped_in_file_is_listed_and_loads(layout_dir: Path) -> None:
    assert "hall" in layout_names()
    assert {"corridor", "room"} <= set(layout_names())
    hall = get_layout("hall")
    assert hall.bounds == (0.0, 0.0, 6.0, 4.0)
    assert len(hall.scenarios) == 4
    assert "pillar" in hall.obstacle_names


def test_without_the_variable_it_is_not_there(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.delenv(LAYOUT_DIR_ENV, raising=False)
    assert "hall" not in layout_names()
    with pytest.raises(LayoutError, match="unknown layout 'hall'"):
        get_layout("hall")


def test_the_env_runs_in_it(layout_dir: Path) -> None:
    env = NavEnv(layout="hall")
    obs, _ = env.reset(seed=3)
    assert np.all(np.isfinite(obs))
    assert env.observation_space.contains(obs.astype(env.observation_space.dtype))
    for _ in range(5):
        obs, reward, *_ = env.step(env.action_space.sample())
        assert np.isfinite(reward)


def test_the_cli_and_the_api_list_it(layout_dir: Path, tmp_path: Path) -> None:
    import os

    done = subprocess.run([NAVSTUDY, "layouts", "--json"], capture_output=True, text=True,
                          env=dict(os.environ), timeout=120)
    assert done.returncode == 0, done.stderr
    assert "hall" in [lay["name"] for lay in json.loads(done.stdout)["layouts"]]

    from fastapi.testclient import TestClient

    from server.app import create_app
    from server.settings import Settings

    with TestClient(create_app(Settings(data_dir=tmp_path / "var"))) as client:
        r = client.get("/api/v1/layouts/hall")
        assert r.status_code == 200, r.text
        assert r.json()["name"] == "hall"


def test_content_hash_follows_the_content(layout_dir: Path) -> None:
    before = layout_hash("hall")
    assert len(before) == 64 and before == get_layout("hall").content_hash
    assert before not in (layout_hash("room"), layout_hash("corridor"))
    data = json.loads((layout_dir / "hall.json").read_text())
    data["scenarios"][0]["goal"] = [5.3, 2.0]
    (layout_dir / "hall.json").write_text(json.dumps(data))
    assert layout_hash("hall") != before  # a changed file is a new version, not a cached old one
    data["scenarios"][0]["goal"] = [5.4, 2.0]
    (layout_dir / "hall.json").write_text(json.dumps(data, indent=4))
    assert layout_hash("hall") == before  # formatting is not content


def test_a_name_taken_twice_is_refused(layout_dir: Path) -> None:
    shutil.copy(HALL, layout_dir / "room.json")
    data = json.loads((layout_dir / "room.json").read_text())
    data["name"] = "room"
    (layout_dir / "room.json").write_text(json.dumps(data))
    with pytest.raises(LayoutError, match="'room' is defined twice"):
        layout_names()


def test_a_bad_file_names_the_file_and_the_field(layout_dir: Path) -> None:
    data = json.loads(HALL.read_text())
    data["name"] = "broken"
    data["scenarios"][1]["human"] = [3.0, "north"]
    (layout_dir / "broken.json").write_text(json.dumps(data))
    with pytest.raises(LayoutError) as err:
        get_layout("broken")
    assert "broken.json" in str(err.value)
    assert "scenarios.1.human" in str(err.value)


def test_a_missing_directory_is_refused(monkeypatch: pytest.MonkeyPatch, tmp_path: Path) -> None:
    monkeypatch.setenv(LAYOUT_DIR_ENV, str(tmp_path / "nowhere"))
    with pytest.raises(LayoutError, match="not a directory"):
        layout_names()
