"""Hand-built strokes and measurements shared by the demonstration processing tests.

Strokes are built from the layout numbers (``sim/layouts/*.json``):

- room, 5 x 5 m: robot start (0.6, 2.5) facing east, goal (4.4, 2.5) in scenarios 0 and 2;
  (2.2, 0.6) facing north to (2.2, 4.4) in 1; (0.6, 4.4) to (4.4, 2.2) in 3. Human at
  (2.5, 2.5) (scenarios 0, 1), (2.5, 3.4) (2) and (2.9, 1.9) (3); table box centre (3.9, 0.9),
  size (1.4, 0.8), i.e. x in [3.2, 4.6], y in [0.5, 1.3].
- corridor, 8 x 2.2 m: robot start (0.6, 1.1), goal (7.4, 1.1); human at (4.0, 0.4) (scenario
  0), (4.0, 1.1) (1, 2: the middle) and (4.0, 1.8) (3).
"""

from __future__ import annotations

import numpy as np
import pytest

from demos.processing import N_AUG, DemoRejected, ProcessedDemo, process_stroke
from demos.stroke import Stroke

LAYOUTS = ("corridor", "room")
N_EXEC = N_AUG + 1


def make_stroke(layout: str, scenario: int, pts) -> Stroke:
    pts = np.asarray(pts, dtype=np.float64).reshape(-1, 3)
    return Stroke(layout=layout, scenario=scenario, points=[tuple(p) for p in pts.tolist()])


def line(x0: float, y0: float, x1: float, y1: float, n: int = 50, v: float = 0.2) -> np.ndarray:
    """``n`` evenly spaced points from (x0, y0) to (x1, y1) at speed ``v``."""
    return np.column_stack([np.linspace(x0, x1, n), np.linspace(y0, y1, n), np.full(n, v)])


def gentle_curve(n: int = 80) -> np.ndarray:
    """Room, scenario 2 (human north at (2.5, 3.4)): a parabola leaving the start due east,
    bending 0.4 m south over 3 m, speeding up from 0.15 to 0.22 m/s."""
    x = np.linspace(0.6, 3.6, n)
    y = 2.5 - 0.4 * ((x - 0.6) / 3.0) ** 2
    return np.column_stack([x, y, np.linspace(0.15, 0.22, n)])


def s_curve(n: int = 50) -> np.ndarray:
    """Room, scenario 2: a noise-free S-curve, +-0.3 m over 3 m, at 0.2 m/s."""
    x = np.linspace(0.6, 3.6, n)
    y = 2.5 - 0.3 * np.sin(2 * np.pi * (x - 0.6) / 3.0)
    return np.column_stack([x, y, np.full(n, 0.2)])


def reject(stroke: Stroke) -> DemoRejected:
    with pytest.raises(DemoRejected) as info:
        process_stroke(stroke)
    return info.value


def polyline_distance(p: np.ndarray, poly: np.ndarray) -> np.ndarray:
    """Distance of each point ``(P, 2)`` to the polyline ``(N, 2)``."""
    _, dist = _project(p, poly)
    return dist


def _project(p: np.ndarray, poly: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Nearest point of a polyline for each of ``p``: (fractional vertex index, distance)."""
    a, ab = poly[:-1], np.diff(poly, axis=0)
    ap = p[:, None, :] - a[None]
    seg2 = np.maximum(np.einsum("ij,ij->i", ab, ab), 1e-18)
    t = np.clip(np.einsum("pij,ij->pi", ap, ab) / seg2, 0.0, 1.0)
    d = np.hypot(*(ap - t[..., None] * ab).transpose(2, 0, 1))
    j = np.argmin(d, axis=1)
    rows = np.arange(len(p))
    return j + t[rows, j], d[rows, j]


def drawn_speed_at(pts: np.ndarray, xy: np.ndarray) -> np.ndarray:
    """The drawn speed profile at positions ``xy``: each position is projected to the drawn
    polyline, its normalised chord length k found, and the drawn speeds interpolated in k."""
    chord = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(pts[:, :2], axis=0).T))])
    k = chord / chord[-1]
    frac_idx, _ = _project(xy, pts[:, :2])
    k_at = np.interp(frac_idx, np.arange(len(k)), k)
    return np.interp(k_at, k, pts[:, 2])


def wrap(a):
    return (np.asarray(a) + np.pi) % (2 * np.pi) - np.pi


def exec_bounds(demo: ProcessedDemo) -> tuple[np.ndarray, np.ndarray]:
    """First and last transition index of each execution."""
    ex = demo.execution
    first = np.flatnonzero(np.r_[True, ex[1:] != ex[:-1]])
    last = np.flatnonzero(np.r_[ex[1:] != ex[:-1], True])
    return first, last
