"""Matplotlib drawings of layouts and trajectories, as files.

Figures are ``matplotlib.figure.Figure`` objects with no pyplot and no process-wide backend
switch: each figure renders itself (``savefig`` uses Agg for PNG), so server threads can draw
side by side and nothing is left open in a global figure registry.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from matplotlib.axes import Axes
from matplotlib.figure import Figure
from matplotlib.patches import Circle, Polygon

from sim.config import NavConfig
from sim.layout import Layout, Scenario
from sim.robot import ROBOT_RADIUS


def _box_corners(center: np.ndarray, half: np.ndarray, yaw: float) -> np.ndarray:
    c, s = np.cos(yaw), np.sin(yaw)
    local = np.array([[-1, -1], [1, -1], [1, 1], [-1, 1]]) * half
    return center + local @ np.array([[c, s], [-s, c]])


def draw_layout(ax: Axes, layout: Layout) -> None:
    """Walls grey, furniture brown, the walkable bounds dashed."""
    for kind, c, h, yaw in zip(layout.obstacle_kinds, layout.box_center, layout.box_half,
                               layout.box_yaw, strict=True):
        color = "#8c564b" if kind == "furniture" else "#555555"
        ax.add_patch(Polygon(_box_corners(c, h, yaw), closed=True, color=color))
    x0, y0, x1, y1 = layout.bounds
    ax.plot([x0, x1, x1, x0, x0], [y0, y0, y1, y1, y0], ls="--", lw=0.5, color="#999999")
    ax.set_aspect("equal")
    ax.set_xlim(x0 - 0.3, x1 + 0.3)
    ax.set_ylim(y0 - 0.3, y1 + 0.3)


def draw_human(ax: Axes, pose: tuple[float, float, float], color: str,
               radius: float = NavConfig().human_radius, label: str | None = None) -> None:
    """The human as a disc with an arrow along its body orientation."""
    x, y, yaw = pose
    ax.add_patch(Circle((x, y), radius, color=color, alpha=0.35, label=label))
    ax.arrow(x, y, 0.45 * np.cos(yaw), 0.45 * np.sin(yaw), width=0.03, color=color,
             length_includes_head=True)


def draw_scenario(ax: Axes, scenario: Scenario) -> None:
    """Human (with facing), robot start (with heading) and goal of one scenario."""
    draw_human(ax, scenario.human, scenario.color, label=f"scenario {scenario.id}")
    rx, ry, ryaw = scenario.robot_start
    ax.add_patch(Circle((rx, ry), ROBOT_RADIUS, fill=False, color="black"))
    ax.arrow(rx, ry, 0.3 * np.cos(ryaw), 0.3 * np.sin(ryaw), width=0.015, color="black")
    ax.plot(*scenario.goal, marker="^", color="green", ms=10)


def pose_labels(layout: Layout) -> list[tuple[float, float, str]]:
    """Where each scenario's robot start and goal are, as ``(x, y, "start 0, 2")`` labels: one
    per place, naming every scenario that starts (or ends) there, so that the rendered layout
    tells which start belongs to which pair (the room's pairs 0 and 2 share theirs)."""
    places: dict[tuple[str, float, float], list[int]] = {}
    for sc in layout.scenarios:
        for kind, (x, y) in (("start", sc.robot_start[:2]), ("goal", sc.goal)):
            places.setdefault((kind, round(float(x), 3), round(float(y), 3)), []).append(sc.id)
    return [(x, y, f"{kind} {', '.join(map(str, ids))}")
            for (kind, x, y), ids in places.items()]


def render_layouts(layouts: list[Layout], out: str | Path) -> Path:
    """One panel per layout with all its scenarios; writes a PNG and returns its path."""
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    widths = [lay.bounds[2] - lay.bounds[0] + 0.6 for lay in layouts]
    fig = Figure(figsize=(13, 4.5))
    axes = fig.subplots(1, len(layouts), gridspec_kw={"width_ratios": widths}, squeeze=False)
    for ax, layout in zip(axes[0], layouts, strict=True):
        draw_layout(ax, layout)
        for sc in layout.scenarios:
            draw_scenario(ax, sc)
        for x, y, text in pose_labels(layout):
            ax.annotate(text, (x, y), xytext=(6, 6), textcoords="offset points", fontsize=7,
                        color="green" if text.startswith("goal") else "black")
        ax.set_title(f"{layout.name}: {len(layout.scenarios)} scenarios")
        ax.set_xlabel("x [m]")
        ax.set_ylabel("y [m]")
        ax.legend(loc="upper right", fontsize=7)
    fig.tight_layout()
    fig.savefig(out, dpi=110)
    return out
