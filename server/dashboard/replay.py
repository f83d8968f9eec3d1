"""Replay a demonstration in the browser: the executed path, animated over its top-down plot.

The server draws the still part once with the CLI's own drawing functions (``sim.plot``: the
layout, the person with their facing, the goal; the executed path faint) and sends, with the
image, every executed pose in the image's pixel coordinates and its time. ``static/replay.js``
moves the robot along them in real time (or faster) and draws the trail; no figure is drawn
per frame.
"""

from __future__ import annotations

import base64
import io
import json

import numpy as np
from matplotlib.figure import Figure

from demos.processing import DemoRejected, process_stroke
from demos.stroke import Stroke
from sim.layout import get_layout
from sim.plot import draw_human, draw_layout
from sim.robot import ROBOT_RADIUS

DPI = 100


def replay_data(stroke: Stroke) -> dict:
    """The replay of ``stroke``: ``image`` (a PNG data URL), its ``width``/``height`` in pixels,
    ``frames`` as ``[t, x, y, heading_x, heading_y]`` in pixels, the robot's radius in pixels.

    Raises:
        DemoRejected: the stroke is not accepted by today's processing (nothing to replay).
    """
    demo = process_stroke(stroke)
    layout = get_layout(stroke.layout)
    sc = layout.scenario(stroke.scenario)
    x0, y0, x1, y1 = layout.bounds
    fig = Figure(figsize=(min(9.0, 0.9 + 0.8 * (x1 - x0)), 0.7 + 0.8 * (y1 - y0)), dpi=DPI)
    ax = fig.subplots()
    draw_layout(ax, layout)
    draw_human(ax, sc.human, sc.color)
    path = demo.path
    ax.plot(path[:, 0], path[:, 1], "-", color="#9db4c8", lw=1.5)
    ax.plot(*path[-1, :2], marker="^", color="green", ms=11)
    ax.set_title(f"{layout.name} scenario {sc.id}", fontsize=9)
    fig.tight_layout()
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=DPI)  # no bbox_inches: pixels = display coordinates
    width, height = fig.bbox.width, fig.bbox.height
    to_px = ax.transData.transform
    centre = to_px(path[:, :2])
    ahead = to_px(path[:, :2] + ROBOT_RADIUS * np.stack([np.cos(path[:, 2]),
                                                         np.sin(path[:, 2])], axis=1))
    radius = float(to_px([[ROBOT_RADIUS, 0]])[0, 0] - to_px([[0, 0]])[0, 0])
    frames = [[round(float(t), 3), round(float(c[0]), 1), round(float(height - c[1]), 1),
               round(float(a[0]), 1), round(float(height - a[1]), 1)]
              for t, c, a in zip(demo.times, centre, ahead, strict=True)]
    return {"image": "data:image/png;base64," + base64.b64encode(buf.getvalue()).decode(),
            "width": round(width), "height": round(height), "radius": round(radius, 1),
            "frames": frames, "duration_s": round(float(demo.times[-1]), 2)}


def replay_or_reason(stroke: Stroke) -> tuple[dict | None, str | None]:
    try:
        return replay_data(stroke), None
    except DemoRejected as rej:
        return None, rej.reason


def frames_json(data: dict) -> str:
    return json.dumps(data["frames"], separators=(",", ":"))
