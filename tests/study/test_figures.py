"""study.figures: what the survey bars, the Table II image and the demographics show."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from matplotlib.figure import Figure

from study.figures import (
    demographics_figure,
    likert_figure,
    save_figure,
    table_ii_figure,
)
from study.simulate import simulate_demographics, simulate_study
from study.statistics import analyze_survey, table_ii

LONG = pd.DataFrame(simulate_study(12, seed=5))


def test_likert_bars_are_shares_centred_on_the_neutral_answer() -> None:
    fig = likert_figure(LONG)
    axes = fig.get_axes()
    assert [a.get_title(loc="left") for a in axes] == [
        "q1_comfort", "q2_unpleasant_closeness (R)", "q3_preference_reflected"]
    ev = LONG[LONG.questionnaire == "evaluation"]
    ax = axes[0]
    # 5 segments per condition bar; the bars of one condition share a y
    by_y: dict[float, list] = {}
    for p in ax.patches:
        by_y.setdefault(round(p.get_y(), 6), []).append(p)
    assert len(by_y) == 3
    own_y = max(by_y)  # the first condition is drawn on top
    segs = sorted(by_y[own_y], key=lambda p: p.get_x())
    assert sum(p.get_width() for p in segs) == pytest.approx(100)
    scores = ev[(ev.condition == "own_policy") & (ev.item == "q1_comfort")]["score"]
    share = [100 * np.mean(scores == s) for s in range(1, 6)]
    assert [p.get_width() for p in segs] == pytest.approx(share)
    assert segs[0].get_x() == pytest.approx(-(share[0] + share[1] + share[2] / 2))
    labels = [t.get_text() for t in ax.get_yticklabels()]
    assert labels == ["Ours (n=12)", "DWA (n=12)", "SC (n=12)"]


def test_questionnaires_without_conditions_get_one_bar_per_item() -> None:
    fig = likert_figure(LONG, questionnaire="demo_interface")
    assert len(fig.get_axes()) == 3
    assert all([t.get_text() for t in a.get_yticklabels()] == ["all (n=12)"]
               for a in fig.get_axes())
    with pytest.raises(ValueError, match="no answers of questionnaire 'real_robot'"):
        likert_figure(LONG, questionnaire="real_robot")


def test_the_table_ii_image_holds_the_table_cells_and_settings() -> None:
    a = analyze_survey(LONG)
    fig = table_ii_figure(a, correction="holm")
    table = fig.get_axes()[0].tables[0]
    texts = {c.get_text().get_text() for c in table.get_celld().values()}
    assert texts == {c for row in table_ii(a, correction="holm") for c in row}
    footer = " ".join(t.get_text() for t in fig.texts)
    assert "holm" in footer and "family item: 3 tests" in footer and "n = 12" in footer


def test_demographics_counts_every_participant() -> None:
    rows = simulate_demographics(12, seed=0) + [{"participant": "X", "age_band": None}]
    fig = demographics_figure(rows)
    axes = fig.get_axes()
    assert [a.get_title() for a in axes] == ["age_band", "gender"]
    for ax in axes:
        assert sum(p.get_height() for p in ax.patches) == 13  # missing ones as "not given"
    assert "not given" in [t.get_text() for t in axes[1].get_xticklabels()]
    with pytest.raises(ValueError, match="no demographics"):
        demographics_figure([])


def test_save_writes_png_and_svg(tmp_path: Path) -> None:
    fig = table_ii_figure(analyze_survey(LONG))
    assert isinstance(fig, Figure)
    png, svg = save_figure(fig, tmp_path / "figs", "t2")
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert b"<svg" in svg.read_bytes()[:400]
    with pytest.raises(ValueError, match="png, svg"):
        save_figure(fig, tmp_path, "t2", formats=("jpg",))


def test_figures_never_load_pyplot() -> None:
    code = ("import sys, pandas as pd; import study.figures as f; from study.simulate import "
            "simulate_study; f.likert_figure(pd.DataFrame(simulate_study(3))); "
            "assert 'matplotlib.pyplot' not in sys.modules")
    subprocess.run([sys.executable, "-c", code], check=True, timeout=60)


def test_trajectory_box_plots_have_one_point_per_participant() -> None:
    from study.figures import TRAJECTORY_METRICS, metrics_figure

    rng = np.random.default_rng(1)
    rows = [{"participant": f"P{p:02d}", "condition": cond, "layout": layout, "scenario": s,
             "path_length_ratio": 1.0 + rng.random(), "min_human_distance": rng.random(),
             "path_area": rng.random()}
            for p in range(5) for cond in ("own_policy", "social_cost", "dwa")
            for layout in ("corridor", "room") for s in range(4)]
    fig = metrics_figure(pd.DataFrame(rows))
    axes = fig.get_axes()
    assert len(axes) == 2 * len(TRAJECTORY_METRICS)
    for ax in axes:
        points = [c for c in ax.collections if len(c.get_offsets())]
        assert [len(c.get_offsets()) for c in points] == [5, 5, 5]  # a mean per participant
        assert [t.get_text() for t in ax.get_xticklabels()] == ["Ours", "DWA", "SC"]
    # a point is the participant's mean over the layout's four scenarios
    first = pd.DataFrame(rows).query("layout == 'corridor' and condition == 'own_policy'")
    expected = sorted(first.groupby("participant")["path_length_ratio"].mean())
    assert sorted(axes[0].collections[0].get_offsets()[:, 1]) == pytest.approx(expected)
    with pytest.raises(ValueError, match="no evaluation episodes"):
        metrics_figure(pd.DataFrame())
