"""The participant scene's arithmetic: floor rays, speed keys and colours, cameras, replay
poses.

No viser here, so everything is unit-testable. The scene is z-up in the layout frame (metres);
planar geometry comes from :mod:`sim.geometry`, rotations from ``viser.transforms``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from demos.processing import SPEED_MAX, SPEED_MIN
from sim.layout import Layout, Scenario

N_SPEED_KEYS = 4
# hotkey -> m/s while drawing: keys 1-4 split the participant's speed range evenly
SPEED_KEYS = {str(i + 1): round(SPEED_MIN + i * (SPEED_MAX - SPEED_MIN) / (N_SPEED_KEYS - 1), 2)
              for i in range(N_SPEED_KEYS)}
SPEED_STEP = 0.01  # m/s, the slider's step and one press of a fine-speed key
# (decision) fine speed while drawing, as continuous as the paper's VR trigger: each key press
# (and each auto-repeat of a held key) steps the speed by SPEED_STEP. Z/X sit under the left
# hand beside the mouse and move no camera (W/A/S/D/Q/E and the arrow keys do).
SPEED_DOWN_KEY, SPEED_UP_KEY = "Z", "X"
DEFAULT_SPEED = SPEED_KEYS["2"]  # (decision) m/s, every demonstration starts at this speed
REPLAY_SPEEDUPS = (1, 2, 4)  # the participant's fast-forward choices
VIEWS = {"overview": "Overview", "top": "Top-down", "human": "Human's eye view"}
EYE_HEIGHT = 1.6  # m, camera height of the human's eye view
EYE_FORWARD = 0.25  # m, eye ahead of the human's centre (past the figure's nose)
# Blue (slow) -> green -> yellow -> red (fast), over the participant's speed range.
_STOPS = np.array([[40, 90, 230], [30, 170, 80], [235, 190, 20], [220, 40, 30]], np.float64)


def ray_floor(origin: np.ndarray, through: np.ndarray) -> np.ndarray | None:
    """Where the ray from ``origin`` through ``through`` meets z = 0, or None.

    viser's drag ``end_position`` lies on a camera-facing plane, not on the floor; the ray from
    the camera through it gives the floor point under the pointer. Rays that are parallel to
    the floor or meet it behind the camera (t <= 0) give None.
    """
    o = np.asarray(origin, np.float64)
    d = np.asarray(through, np.float64) - o
    return ray_direction_floor(o, d)


def ray_direction_floor(origin: np.ndarray, direction: np.ndarray) -> np.ndarray | None:
    """Where the ray ``origin + t * direction`` (t > 0) meets z = 0, as ``(x, y)``, or None."""
    o = np.asarray(origin, np.float64)
    d = np.asarray(direction, np.float64)
    if abs(d[2]) < 1e-9:
        return None
    t = -o[2] / d[2]
    if t <= 0:
        return None
    p = o + t * d
    return p[:2]


def hex_rgb(color: str) -> tuple[int, int, int]:
    """``"#d62728"`` -> ``(214, 39, 40)``."""
    c = color.lstrip("#")
    return int(c[0:2], 16), int(c[2:4], 16), int(c[4:6], 16)


def speed_rgb(speed: np.ndarray | float, lo: float = SPEED_MIN,
              hi: float = SPEED_MAX) -> np.ndarray:
    """RGB uint8 colours ``(..., 3)`` of speeds: blue at ``lo`` to red at ``hi``."""
    s = np.clip((np.asarray(speed, np.float64) - lo) / (hi - lo), 0.0, 1.0) * (len(_STOPS) - 1)
    i = np.minimum(np.floor(s).astype(int), len(_STOPS) - 2)
    f = (s - i)[..., None]
    return np.round(_STOPS[i] * (1 - f) + _STOPS[i + 1] * f).astype(np.uint8)


def path_segments(points: np.ndarray, z: float = 0.02) -> tuple[np.ndarray, np.ndarray]:
    """Line segments ``(N-1, 2, 3)`` and per-vertex colours ``(N-1, 2, 3)`` of ``[x, y, v]``.

    Each vertex gets the colour of its own speed, so the path shades where the speed changes.
    """
    pts = np.asarray(points, np.float64).reshape(-1, 3)
    xyz = np.column_stack([pts[:, :2], np.full(len(pts), z)])
    seg = np.stack([xyz[:-1], xyz[1:]], axis=1)
    rgb = speed_rgb(pts[:, 2])
    col = np.stack([rgb[:-1], rgb[1:]], axis=1)
    return seg, col


@dataclass(frozen=True)
class CameraPose:
    """Where a camera preset puts the camera (z-up)."""

    position: tuple[float, float, float]
    look_at: tuple[float, float, float]
    up: tuple[float, float, float] = (0.0, 0.0, 1.0)


PANEL_PX = 400  # (decision) px the side panel covers at the right (control_width "large",
# measured in viser 1.1.1 at 1024 and 1280 px wide); presets frame the scene beside it
FRAME_MARGIN = 0.06  # of the half-screen kept free around the framed scene


def camera_preset(view: str, layout: Layout, scenario: Scenario, aspect: float = 1.6,
                  fov: float = math.radians(75.0), width_px: int | None = None) -> CameraPose:
    """The camera of preset ``view`` (``overview``, ``top`` or ``human``) for a scenario.

    Overview and top-down frame the whole floor, the robot, the person (head included) and the
    goal in the part of the screen the panel leaves free (``width_px`` wide in all, the panel
    :data:`PANEL_PX` of it; unknown width: 1280 px).
    """
    x0, y0, x1, y1 = layout.bounds
    cx, cy = (x0 + x1) / 2, (y0 + y1) / 2
    w, h = x1 - x0, y1 - y0
    free = max(0.45, 1.0 - PANEL_PX / float(width_px or 1280))
    if view == "human":
        hx, hy, yaw = scenario.human
        c, s = math.cos(yaw), math.sin(yaw)
        # Just in front of the figure's nose (0.21 m), so the figure itself is not in view.
        eye = (hx + EYE_FORWARD * c, hy + EYE_FORWARD * s, EYE_HEIGHT)
        return CameraPose(eye, (hx + 2.0 * c, hy + 2.0 * s, 0.9))
    if view == "top":
        # Straight down; the tiny y offset keeps +y up on the screen.
        pos, look = np.array([cx, cy - 1e-3, max(w, h)]), np.array([cx, cy, 0.0])
    elif view == "overview":
        span = max(w, h)
        back = (y1 + 0.45 * span) if overview_side(scenario) > 0 else (y0 - 0.45 * span)
        pos, look = np.array([cx, back, 0.7 * span + 1.0]), np.array([cx, cy, 0.0])
    else:
        raise ValueError(f"unknown view {view!r}; available: {', '.join(VIEWS)}")
    corners = [(x, y, z) for x in (x0, x1) for y in (y0, y1) for z in (0.0, 0.3)]
    keep = corners + [(*scenario.human[:2], EYE_HEIGHT), (*scenario.goal, 0.4)]
    pos, look = frame_points(pos, look, np.array(keep, np.float64), fov, aspect, free)
    return CameraPose(tuple(map(float, pos)), tuple(map(float, look)))


def project_ndc(pos: np.ndarray, look: np.ndarray, pts: np.ndarray, fov: float,
                aspect: float) -> np.ndarray:
    """Normalised screen coordinates ``(N, 2)`` (-1..1, y up) of world points for a z-up
    camera at ``pos`` looking at ``look``; points behind the camera get inf."""
    f = look - pos
    f = f / np.linalg.norm(f)
    r = np.cross(f, [0.0, 0.0, 1.0])
    r = r / np.linalg.norm(r)
    u = np.cross(r, f)
    d = pts - pos
    z = d @ f
    half = math.tan(fov / 2)
    with np.errstate(divide="ignore", invalid="ignore"):
        out = np.column_stack([(d @ r) / (z * half * aspect), (d @ u) / (z * half)])
    out[z <= 1e-6] = np.inf
    return out


def frame_points(pos: np.ndarray, look: np.ndarray, pts: np.ndarray, fov: float,
                 aspect: float, free: float) -> tuple[np.ndarray, np.ndarray]:
    """Move the camera back along its view line until ``pts`` fit the left ``free`` part of
    the screen (with a margin), then slide camera and target together so they sit centred
    there. The view direction never changes."""
    f = look - pos
    r = np.cross(f, [0.0, 0.0, 1.0])
    r /= np.linalg.norm(r)
    u = np.cross(r, f / np.linalg.norm(f))
    half = math.tan(fov / 2)
    pos = look + (pos - look) * 0.25  # from close by, outwards in small steps: the tightest fit
    for _ in range(120):
        ndc = project_ndc(pos, look, pts, fov, aspect)
        if np.all(np.isfinite(ndc)):
            wx = (ndc[:, 0].max() - ndc[:, 0].min()) / 2
            wy = (ndc[:, 1].max() - ndc[:, 1].min()) / 2
            if wx <= free - FRAME_MARGIN and wy <= 1 - FRAME_MARGIN:
                break
        pos = look + (pos - look) * 1.03
    for _ in range(6):  # slide: a shift of s metres moves a point at depth z by s/(z*half)
        ndc = project_ndc(pos, look, pts, fov, aspect)
        depth = float(np.mean((pts - pos) @ ((look - pos) / np.linalg.norm(look - pos))))
        dx = (ndc[:, 0].max() + ndc[:, 0].min()) / 2 - (free - 1.0)
        dy = (ndc[:, 1].max() + ndc[:, 1].min()) / 2
        shift = r * dx * depth * half * aspect + u * dy * depth * half
        pos, look = pos + shift, look + shift
    return pos, look


def overview_side(scenario: Scenario) -> float:
    """-1 to look from the south, +1 from the north: the side the person faces, so that the
    default overview shows their front (a person facing north is seen from the north)."""
    return 1.0 if math.sin(scenario.human[2]) > 0.3 else -1.0


def step_speed(speed: float, steps: int) -> float:
    """``speed`` moved by ``steps`` fine steps, kept within the participant's range."""
    return round(min(SPEED_MAX, max(SPEED_MIN, speed + steps * SPEED_STEP)), 2)


def turn_head(eye: tuple[float, float, float], look_at: tuple[float, float, float],
              angle: float) -> tuple[float, float, float]:
    """The look-at point turned by ``angle`` (rad, counter-clockwise) about the eye's vertical
    axis: a head turn from the human's eye point."""
    dx, dy = look_at[0] - eye[0], look_at[1] - eye[1]
    c, s = math.cos(angle), math.sin(angle)
    return (eye[0] + c * dx - s * dy, eye[1] + s * dx + c * dy, look_at[2])


def view_of_camera(position: np.ndarray, look_at: np.ndarray, layout: Layout,
                   scenario: Scenario, aspect: float = 1.6, width_px: int | None = None) -> str:
    """The view a camera pose really is: a preset's name when the camera sits at that preset's
    eye point (a head turn keeps the human's eye point), else ``free`` (turned or zoomed by
    the participant)."""
    pos = np.asarray(position, np.float64)
    for name in VIEWS:
        cam = camera_preset(name, layout, scenario, aspect=aspect, width_px=width_px)
        tol = 0.15 if name == "human" else 0.25 * max(1.0, float(np.linalg.norm(
            np.subtract(cam.position, cam.look_at))) / 4)
        if np.linalg.norm(pos - np.asarray(cam.position)) <= tol:
            if name == "human" or np.linalg.norm(np.asarray(look_at) - cam.look_at) <= tol:
                return name
    return "free"


def band_mesh(points: np.ndarray, half_width: float, z: float = 0.006
              ) -> tuple[np.ndarray, np.ndarray] | None:
    """A flat strip ``half_width`` either side of the path ``[x, y, ...]``: vertices
    ``(2N, 3)`` and faces ``(2(N-1), 3)``, or None for fewer than 2 points. It shows the floor
    the robot's body sweeps, so clearance can be judged while drawing."""
    p = np.asarray(points, np.float64)
    p = p.reshape(len(p), -1)[:, :2]
    if len(p) < 2:
        return None
    d = np.gradient(p, axis=0)
    n = np.column_stack([-d[:, 1], d[:, 0]])
    n /= np.maximum(np.linalg.norm(n, axis=1, keepdims=True), 1e-9)
    left, right = p + half_width * n, p - half_width * n
    verts = np.empty((2 * len(p), 3))
    verts[0::2, :2], verts[1::2, :2], verts[:, 2] = left, right, z
    i = np.arange(len(p) - 1)
    faces = np.concatenate([np.column_stack([2 * i, 2 * i + 1, 2 * i + 2]),
                            np.column_stack([2 * i + 1, 2 * i + 3, 2 * i + 2])])
    return verts, faces.astype(np.int32)


def interpolate_poses(poses: np.ndarray, dt: float, times: np.ndarray) -> np.ndarray:
    """Poses ``(len(times), 3)`` interpolated from ``poses (T, 3)`` sampled every ``dt`` s.

    Positions are linear between steps; yaw is unwrapped first so it never spins the long way.
    """
    p = np.asarray(poses, np.float64).reshape(-1, 3)
    t_src = dt * np.arange(len(p))
    t = np.clip(np.asarray(times, np.float64), 0.0, t_src[-1])
    yaw = np.unwrap(p[:, 2])
    return np.column_stack([np.interp(t, t_src, p[:, 0]), np.interp(t, t_src, p[:, 1]),
                            np.interp(t, t_src, yaw)])


def majority_view(views: list[str | None]) -> str | None:
    """The view most points were drawn in (first one on ties), or None."""
    counts: dict[str, int] = {}
    for v in views:
        if v is not None:
            counts[v] = counts.get(v, 0) + 1
    return max(counts, key=counts.__getitem__) if counts else None
