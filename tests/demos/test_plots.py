"""Demonstration and layout figures: matplotlib Figures without pyplot, safe in threads."""

from __future__ import annotations

import subprocess
import sys
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

from demos.personas import persona_strokes
from demos.plots import plot_demo
from demos.processing import process_stroke
from sim.layout import get_layout
from sim.plot import render_layouts

PNG = b"\x89PNG\r\n\x1a\n"


def test_importing_the_figures_switches_no_backend_and_loads_no_pyplot() -> None:
    # rcParams' raw entry: get_backend() itself would resolve (and import pyplot)
    code = ("import sys, matplotlib; raw = lambda: dict.__getitem__(matplotlib.rcParams, "
            "'backend'); before = raw(); import sim.plot, demos.plots; "
            "assert 'matplotlib.pyplot' not in sys.modules, 'pyplot imported'; "
            "assert raw() == before, 'backend switched'")
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                          timeout=120)
    assert done.returncode == 0, done.stderr


def test_figures_drawn_in_threads_at_once(tmp_path: Path) -> None:
    stroke = persona_strokes("wall-follow", "corridor", scenarios=[0])[0]
    demo = process_stroke(stroke)

    def draw(i: int) -> Path:
        if i % 2:
            return render_layouts([get_layout("corridor"), get_layout("room")],
                                  tmp_path / f"layouts_{i}.png")
        return plot_demo(stroke, demo if i % 4 == 0 else None, tmp_path / f"demo_{i}.png",
                         reason=None if i % 4 == 0 else "a reason")

    with ThreadPoolExecutor(4) as pool:
        paths = list(pool.map(draw, range(8)))
    for p in paths:
        assert p.read_bytes()[:8] == PNG and p.stat().st_size > 10_000


def test_the_rendered_layouts_say_which_start_and_goal_is_whose() -> None:
    """Every robot start and goal is labelled with the scenarios (pairs) that use it; where
    pairs share one (the room's 0 and 2), one label names both."""
    from sim.plot import pose_labels

    room = get_layout("room")
    labels = {text: (x, y) for x, y, text in pose_labels(room)}
    starts = sorted(t for t in labels if t.startswith("start"))
    goals = sorted(t for t in labels if t.startswith("goal"))
    assert starts == ["start 0, 2", "start 1", "start 3"]
    assert goals == ["goal 0, 2", "goal 1", "goal 3"]
    by_id = {sc.id: sc for sc in room.scenarios}
    assert labels["start 1"] == tuple(by_id[1].robot_start[:2])
    assert labels["goal 3"] == tuple(by_id[3].goal)
    corridor = [t for _, _, t in pose_labels(get_layout("corridor"))]
    named = sorted(int(i) for t in corridor if t.startswith("start")
                   for i in t.split(" ", 1)[1].split(", "))
    assert named == [0, 1, 2, 3]  # every pair's start is named once
