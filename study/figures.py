"""Figures of a study's analysis, as matplotlib ``Figure`` objects (no pyplot, no backend
switch: each figure renders itself, so server threads can draw).

- :func:`likert_figure` — diverging stacked Likert bars per item and condition, as the seed
  paper's survey figure (and for questionnaires without conditions, one bar per item);
- :func:`table_ii_figure` — Table II (z and adjusted p with stars) as an image, with its
  settings underneath;
- :func:`demographics_figure` — counts of each demographics field of the sample;
- :func:`metrics_figure` — the paper's Fig. 4 e-g as box plots with every participant's point:
  the evaluation episodes' trajectory metrics per layout and condition.

:func:`save_figure` writes one figure as PNG and SVG.
"""

from __future__ import annotations

from collections import Counter
from collections.abc import Iterable, Mapping, Sequence
from pathlib import Path
from typing import Any

import matplotlib
import numpy as np
import pandas as pd
from matplotlib.figure import Figure

from study.conditions import CONDITIONS
from study.descriptives import item_polarity, likert_counts
from study.questionnaires import ANCHORS, LIKERT
from study.statistics import LABELS, SurveyAnalysis, table_ii

FORMATS = ("png", "svg")


def _colors() -> list[tuple[float, ...]]:
    """Disagree in reds, neutral grey, agree in blues (a colour-blind-safe diverging map)."""
    cmap = matplotlib.colormaps["RdBu"]
    cols = [cmap(x) for x in np.linspace(0.12, 0.88, len(LIKERT))]
    cols[len(LIKERT) // 2] = (0.82, 0.82, 0.82, 1.0)
    return cols


def likert_figure(long: pd.DataFrame, *, questionnaire: str = "evaluation",
                  title: str | None = None) -> Figure:
    """Diverging stacked bars: the share of each answer per item (panel) and condition (bar).

    Bars are centred on the middle of the neutral answer, so agreement extends right and
    disagreement left. Every answer counts (repeated ratings too). Reverse-keyed items are
    marked "(R)": for them, agreeing is the bad rating.

    Raises:
        ValueError: no answers of ``questionnaire``.
    """
    counts = likert_counts(long, questionnaire)
    if counts.empty:
        raise ValueError(f"no answers of questionnaire {questionnaire!r} to draw")
    items = list(pd.unique(counts["item"]))
    conditions = [c for c in (*CONDITIONS, "") if c in set(counts["condition"])]
    fig = Figure(figsize=(8.0, 0.6 + (0.45 * len(conditions) + 0.55) * len(items)),
                 layout="constrained")
    axes = fig.subplots(len(items), 1, sharex=True, squeeze=False)[:, 0]
    colors = _colors()
    points = [str(s) for s in LIKERT]
    mid = len(points) // 2
    for ax, item in zip(axes, items, strict=True):
        rows = counts[counts["item"] == item].set_index("condition").reindex(conditions)
        shares = rows[points].fillna(0).to_numpy(float)
        totals = shares.sum(axis=1, keepdims=True)
        shares = 100 * shares / np.where(totals == 0, 1, totals)
        left = -(shares[:, :mid].sum(axis=1) + shares[:, mid] / 2)
        y = np.arange(len(conditions))[::-1]
        for k in range(len(points)):
            ax.barh(y, shares[:, k], left=left, color=colors[k], edgecolor="white",
                    linewidth=0.5, label=f"{points[k]} {ANCHORS[k]}")
            left = left + shares[:, k]
        ax.axvline(0, color="black", linewidth=0.8)
        ax.set_yticks(y, [f"{LABELS.get(c, c or 'all')} (n={int(t)})"
                          for c, t in zip(conditions, totals[:, 0], strict=True)])
        reverse = item_polarity(questionnaire, item)[0] == "reverse"
        ax.set_title(f"{item} (R)" if reverse else item, loc="left", fontsize=10)
        ax.set_xlim(-100, 100)
    axes[-1].set_xlabel("share of answers (%), left: disagree, right: agree")
    axes[0].legend(ncols=len(points), loc="lower left", bbox_to_anchor=(0, 1.25),
                   fontsize=7, frameon=False)
    per = " per condition" if conditions != [""] else ""
    fig.suptitle(title or f"{questionnaire}: answers{per}", fontsize=11)
    return fig


def table_ii_figure(analysis: SurveyAnalysis | Mapping[str, Any], *,
                    correction: str = "bonferroni") -> Figure:
    """Table II as an image: z (adjusted p) and stars per item x pair, and the settings."""
    data = analysis.to_dict() if isinstance(analysis, SurveyAnalysis) else analysis
    cells = table_ii(data, correction=correction)  # type: ignore[arg-type]
    s = data["settings"]
    fig = Figure(figsize=(2.6 + 1.7 * (len(cells[0]) - 1), 1.3 + 0.3 * len(cells)))
    ax = fig.add_axes((0.02, 0.22, 0.96, 0.64))
    ax.axis("off")
    t = ax.table(cellText=cells[1:], colLabels=cells[0], loc="upper center", cellLoc="center")
    t.auto_set_font_size(False)
    t.set_fontsize(9)
    t.auto_set_column_width(list(range(len(cells[0]))))
    t.scale(1.0, 1.4)
    footer = (f"z (p, {correction}, family {s['family']}: {s['family_size']} tests); "
              f"* p < .05, ** p < .01, *** p < .001. n = {data['n_participants']} participants. "
              f"zero method {s['zero_method']}, tie-corrected z, "
              f"{'with' if s['continuity_correction'] else 'no'} continuity correction. "
              "(R): reverse-keyed item, raw z.")
    fig.text(0.02, 0.04, footer, fontsize=7, wrap=True)
    fig.suptitle(f"{data['questionnaire']}: paired Wilcoxon signed-rank tests", fontsize=11)
    return fig


def demographics_figure(records: Iterable[Mapping[str, Any]], *,
                        fields: Sequence[str] | None = None) -> Figure:
    """Counts of each demographics field (one panel per field; missing answers counted).

    Args:
        records: one mapping per participant (e.g. ``{"age_band": "25-34", ...}``).
        fields: the fields to draw (default: every field but ``participant``).

    Raises:
        ValueError: no records or no fields.
    """
    rows = list(records)
    names = list(fields) if fields is not None else list(dict.fromkeys(
        k for r in rows for k in r if k != "participant"))
    if not rows or not names:
        raise ValueError("no demographics to draw")
    fig = Figure(figsize=(3.4 * len(names), 3.0), layout="constrained")
    axes = fig.subplots(1, len(names), squeeze=False)[0]
    for ax, name in zip(axes, names, strict=True):
        counts = Counter("not given" if r.get(name) in (None, "") else str(r[name])
                         for r in rows)
        labels = sorted(counts)
        ax.bar(labels, [counts[k] for k in labels], color="#4c78a8")
        ax.set_title(name, fontsize=10)
        ax.tick_params(axis="x", labelrotation=30, labelsize=8)
        ax.set_ylabel("participants")
    fig.suptitle(f"Sample: {len(rows)} participants", fontsize=11)
    return fig


# the trajectory metrics of Fig. 4 e-g, with their axis labels
TRAJECTORY_METRICS = {"path_length_ratio": "relative path length",
                      "min_human_distance": "min. human distance (m)",
                      "path_area": "path area (m²)"}


def metrics_figure(episodes: pd.DataFrame, *, title: str | None = None) -> Figure:
    """Box plots with individual points: one panel per layout (row) and metric (column), one
    box per condition. A point is one participant's mean over the layout's scenarios, the
    value the paired tests use (``server``'s episode-metrics analysis).

    ``episodes`` has one row per evaluation episode with ``participant``, ``condition``,
    ``layout`` and the metric columns.

    Raises:
        ValueError: no episodes, or a metric column missing.
    """
    if episodes.empty:
        raise ValueError("no evaluation episodes to draw")
    missing = sorted(set(TRAJECTORY_METRICS) - set(episodes.columns))
    if missing:
        raise ValueError(f"evaluation episodes lack the metric column(s) {', '.join(missing)}")
    layouts = sorted(pd.unique(episodes["layout"]))
    conditions = [c for c in CONDITIONS if c in set(episodes["condition"])]
    means = (episodes.groupby(["layout", "condition", "participant"], sort=False)
             [list(TRAJECTORY_METRICS)].mean().reset_index())
    fig = Figure(figsize=(3.2 * len(TRAJECTORY_METRICS), 2.8 * len(layouts)),
                 layout="constrained")
    axes = fig.subplots(len(layouts), len(TRAJECTORY_METRICS), squeeze=False)
    rng = np.random.default_rng(0)  # the points' horizontal jitter only
    for r, layout in enumerate(layouts):
        part = means[means["layout"] == layout]
        for c, (metric, label) in enumerate(TRAJECTORY_METRICS.items()):
            ax = axes[r, c]
            data = [part.loc[part["condition"] == cond, metric].to_numpy(float)
                    for cond in conditions]
            ax.boxplot(data, widths=0.5, showfliers=False)
            for k, values in enumerate(data, start=1):
                ax.scatter(k + rng.uniform(-0.12, 0.12, len(values)), values, s=14,
                           alpha=0.75, color="#1f77b4", zorder=3)
            ax.set_xticks(range(1, len(conditions) + 1),
                          [LABELS.get(cond, cond) for cond in conditions])
            ax.set_ylabel(label)
            ax.set_title(f"{layout}: {label}", fontsize=9)
    fig.suptitle(title or "Trajectory metrics of the evaluation episodes (per participant)")
    return fig


def save_figure(fig: Figure, directory: str | Path, stem: str,
                formats: Sequence[str] = FORMATS) -> list[Path]:
    """Write ``fig`` as ``directory/stem.png`` and ``.svg`` (the folder is created)."""
    out = Path(directory)
    out.mkdir(parents=True, exist_ok=True)
    paths = []
    for fmt in formats:
        if fmt not in FORMATS:
            raise ValueError(f"figure format must be one of {', '.join(FORMATS)}, got {fmt!r}")
        path = out / f"{stem}.{fmt}"
        fig.savefig(path, dpi=130)
        paths.append(path)
    return paths
