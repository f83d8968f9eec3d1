"""The demonstration commands: `navstudy personas`, `process-demo`, `demoset`, `bench demos`."""

from __future__ import annotations

import json
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from demos.demoset import load_demoset
from demos.stroke import Stroke, load_stroke, save_stroke
from server.cli import main

PNG_MAGIC = b"\x89PNG\r\n\x1a\n"
SUMMARY_KEYS = {"accepted", "reason", "n_executions", "n_transitions", "max_deviation_m",
                "length_m", "duration_s", "min_human_distance_m"}


def cli(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "server.cli", *args], capture_output=True,
                          text=True, cwd=Path(__file__).resolve().parents[2])


def line_points(x0, y0, x1, y1, n=40, v=0.2):
    return np.column_stack([np.linspace(x0, x1, n), np.linspace(y0, y1, n),
                            np.full(n, v)]).tolist()


@pytest.fixture(scope="module")
def persona_dir(tmp_path_factory) -> Path:
    """`navstudy personas front-curve --layout room` output (written once for the module)."""
    out = tmp_path_factory.mktemp("personas")
    assert main(["personas", "front-curve", "--layout", "room", "--out", str(out)]) == 0
    return out


@pytest.fixture()
def accepted_file(tmp_path) -> Path:
    # room, scenario 2 (human north of the path): a straight 1.5 m line south-east
    stroke = Stroke(layout="room", scenario=2, points=line_points(0.6, 2.5, 2.0, 2.0))
    return save_stroke(stroke, tmp_path / "ok.json")


@pytest.fixture()
def rejected_file(tmp_path) -> Path:
    # room, scenario 0: straight through the human standing at (2.5, 2.5)
    stroke = Stroke(layout="room", scenario=0, points=line_points(0.6, 2.5, 4.4, 2.5))
    return save_stroke(stroke, tmp_path / "through_human.json")


# -- personas -------------------------------------------------------------------------------
def test_personas_writes_loadable_strokes(persona_dir):
    files = sorted(persona_dir.glob("*.json"))
    per_scenario: dict[int, int] = {}
    for f in files:
        assert re.fullmatch(r"front-curve_room_s\d_\d\.json", f.name), f.name
        stroke = load_stroke(f)
        assert stroke.layout == "room" and stroke.view == "overview"
        assert len(stroke.points) > 50
        per_scenario[stroke.scenario] = per_scenario.get(stroke.scenario, 0) + 1
    assert sorted(per_scenario) == [0, 1, 2, 3]
    assert all(3 <= n <= 5 for n in per_scenario.values()), per_scenario


def test_personas_message(tmp_path, capsys):
    assert main(["personas", "wall-follow", "--layout", "corridor", "--out",
                 str(tmp_path), "--seed", "3"]) == 0
    out = capsys.readouterr().out
    n = len(list(tmp_path.glob("*.json")))
    assert f"wrote {n} strokes of wall-follow in corridor to {tmp_path}" in out
    assert "per scenario: 0: " in out


def test_personas_unknown_name(tmp_path, capsys):
    with pytest.raises(SystemExit) as info:
        main(["personas", "zigzag", "--layout", "room", "--out", str(tmp_path)])
    assert info.value.code == 2
    assert "navstudy: error: unknown persona 'zigzag'" in capsys.readouterr().err


# -- process-demo ---------------------------------------------------------------------------
def test_process_demo_json_accepted(persona_dir, capsys):
    f = sorted(persona_dir.glob("*.json"))[0]
    assert main(["process-demo", str(f), "--json"]) == 0
    result = json.loads(capsys.readouterr().out)
    assert set(result) == SUMMARY_KEYS
    assert result["accepted"] is True and result["reason"] is None
    assert result["n_executions"] == 16
    assert result["n_transitions"] > 16
    assert 0.0 <= result["max_deviation_m"] <= 0.02
    assert 2.0 < result["length_m"] < 6.0 and result["duration_s"] > 0
    assert 0.5 < result["min_human_distance_m"] < 1.5


def test_process_demo_json_rejected(rejected_file):
    proc = cli("process-demo", str(rejected_file), "--json")
    assert proc.returncode == 2
    result = json.loads(proc.stdout)
    assert set(result) == SUMMARY_KEYS
    assert result["accepted"] is False
    assert "touch the human" in result["reason"]
    assert result["n_executions"] == 0 and result["n_transitions"] == 0
    assert result["max_deviation_m"] is None and result["length_m"] is None
    assert "Traceback" not in proc.stderr


def test_process_demo_text(accepted_file, rejected_file, capsys):
    assert main(["process-demo", str(accepted_file)]) == 0
    out = capsys.readouterr().out
    assert out.startswith("accepted: ") and "from 16 executions" in out
    assert main(["process-demo", str(rejected_file)]) == 2
    out = capsys.readouterr().out
    assert out.startswith("rejected: ") and "too close to the person" in out


@pytest.mark.parametrize("which", ["accepted", "rejected"])
def test_process_demo_plot(which, accepted_file, rejected_file, tmp_path, capsys):
    stroke = accepted_file if which == "accepted" else rejected_file
    png = tmp_path / "plots" / f"{which}.png"
    code = main(["process-demo", str(stroke), "--plot", str(png)])
    assert code == (0 if which == "accepted" else 2)
    assert png.read_bytes()[:8] == PNG_MAGIC
    assert png.stat().st_size > 5000


MALFORMED = {
    "not-json": ("this is not json {", "is not a stroke (<file>: Invalid JSON"),
    "no-points": ('{"layout": "room", "scenario": 0}', "is not a stroke (points: Field required)"),
    "short-point": ('{"layout": "room", "scenario": 0, "points": [[0.6, 2.5]]}',
                    "is not a stroke (points.0"),
    "negative-scenario": ('{"layout": "room", "scenario": -1, "points": []}',
                          "is not a stroke (scenario:"),
}


@pytest.mark.parametrize("case", MALFORMED)
def test_process_demo_malformed_file(tmp_path, capsys, case):
    content, text = MALFORMED[case]
    path = tmp_path / "bad.json"
    path.write_text(content)
    with pytest.raises(SystemExit) as info:
        main(["process-demo", str(path), "--json"])
    assert info.value.code == 2
    captured = capsys.readouterr()
    assert captured.err.startswith(f"navstudy: error: {path} ")
    assert text in captured.err
    assert captured.out == ""


def test_process_demo_malformed_file_no_traceback(tmp_path):
    path = tmp_path / "bad.json"
    path.write_text('{"layout": "room", "scenario": 0}')
    proc = cli("process-demo", str(path), "--json")
    assert proc.returncode == 2
    assert proc.stderr == f"navstudy: error: {path} is not a stroke (points: Field required)\n"
    assert proc.stdout == ""


def test_process_demo_missing_file(tmp_path, capsys):
    with pytest.raises(SystemExit) as info:
        main(["process-demo", str(tmp_path / "nope.json")])
    assert info.value.code == 2
    assert f"navstudy: error: stroke file {tmp_path / 'nope.json'} does not exist" in (
        capsys.readouterr().err)


@pytest.mark.parametrize("kind", ["binary", "directory"])
def test_process_demo_unreadable_file(tmp_path, capsys, kind):
    path = tmp_path / "stroke.json"
    if kind == "binary":
        path.write_bytes(PNG_MAGIC + b"\xff\xfe not text")
    else:
        path.mkdir()
    with pytest.raises(SystemExit) as info:  # today: UnicodeDecodeError / IsADirectoryError
        main(["process-demo", str(path)])
    assert info.value.code == 2
    assert capsys.readouterr().err.startswith("navstudy: error: ")


# -- demoset --------------------------------------------------------------------------------
def test_demoset_command(persona_dir, rejected_file, tmp_path, capsys):
    strokes = tmp_path / "strokes"
    strokes.mkdir()
    for f in persona_dir.glob("*.json"):
        (strokes / f.name).write_text(f.read_text())
    (strokes / "zz_rejected.json").write_text(rejected_file.read_text())
    corridor = Stroke(layout="corridor", scenario=0, points=line_points(0.6, 1.1, 2.0, 1.3))
    save_stroke(corridor, strokes / "corridor.json")  # another layout: not in this set
    n_persona = len(list(persona_dir.glob("*.json")))
    out_file = tmp_path / "sets" / "p01_room.npz"
    assert main(["demoset", str(strokes), "--layout", "room", "--out", str(out_file),
                 "--participant", "P01"]) == 0
    out = capsys.readouterr().out
    assert "skipped zz_rejected.json: The robot would come too close to the person" in out
    assert "corridor.json" not in out
    assert f"wrote {out_file}: {n_persona} demonstrations" in out
    ds = load_demoset(out_file)
    assert ds.layout == "room" and ds.participant == "P01" and ds.n_demos == n_persona
    assert {s.layout for s in ds.strokes} == {"room"}
    assert sorted(set(ds.execution.tolist())) == list(range(16))
    n = int(re.search(r"demonstrations, (\d+) transitions", out).group(1))
    assert ds.transitions.size == n


def test_demoset_empty_dir(tmp_path, capsys):
    with pytest.raises(SystemExit) as info:
        main(["demoset", str(tmp_path), "--layout", "room", "--out", str(tmp_path / "x.npz")])
    assert info.value.code == 2
    assert "navstudy: error: no stroke files (*.json) in" in capsys.readouterr().err


def test_demoset_no_accepted(rejected_file, tmp_path, capsys):
    with pytest.raises(SystemExit) as info:
        main(["demoset", str(rejected_file.parent), "--layout", "room", "--out",
              str(tmp_path / "x.npz")])
    assert info.value.code == 2
    captured = capsys.readouterr()
    assert "skipped through_human.json" in captured.out
    assert "navstudy: error: no accepted room strokes in" in captured.err
    assert not (tmp_path / "x.npz").exists()


# -- bench demos ----------------------------------------------------------------------------
def test_bench_demos_json(capsys):
    assert main(["bench", "demos", "--json", "--repeats", "1"]) == 0
    result = json.loads(capsys.readouterr().out)
    assert result["benchmark"] == "demos"
    assert result["strokes"] > 0 and result["runs"] == result["strokes"]
    for key in ("median_ms", "p90_ms", "max_ms"):
        assert isinstance(result[key], float) and result[key] > 0  # never a time threshold


def test_bench_demos_rejects_zero_repeats(capsys):
    with pytest.raises(SystemExit) as info:
        main(["bench", "demos", "--repeats", "0"])
    assert info.value.code == 2
    err = capsys.readouterr().err
    assert "--repeats" in err and "greater than or equal to 1" in err
