"""Synthetic participants ("personas") that draw strokes the way people do.

Each persona has a navigation preference and draws 3-5 strokes per scenario with human-like
jitter: the start a few centimetres off the robot, uneven point spacing (a mouse sampled at
~20 Hz while the hand speeds up and slows down), a slow wobble of the hand plus small noise, and
speeds that vary a little around the persona's choice. Seeded: the same seed gives the same
strokes.

- ``front-curve``: a smooth curve that passes through the human's field of view at about
  1.0 m (on the side the human faces, where the layout allows; as wide as the walls allow where
  they leave less), slowing down near the human.
- ``wall-follow``: keeps to the walls on the side away from the human (behind them when they
  stand on the robot's line facing across it), as far from the human as the layout allows, and
  drives faster.

The shape is built in the frame of the straight start-goal line: a lateral offset profile
l(t) along it, which keeps the construction the same for every layout.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from demos.processing import SPEED_MAX, SPEED_MIN, DemoRejected, process_stroke
from demos.stroke import Stroke
from sim.geometry import Boxes, LineFrame
from sim.layout import Layout, Scenario, get_layout
from sim.robot import ROBOT_RADIUS

_CLEARANCE = ROBOT_RADIUS + 0.12  # m, persona paths keep this from walls and furniture
_MAX_REDRAWS = 20  # a person redraws a rejected stroke; so does a persona


def _smoothstep(x: np.ndarray) -> np.ndarray:
    x = np.clip(x, 0.0, 1.0)
    return x * x * (3 - 2 * x)


def _free(boxes: Boxes, layout: Layout, xy: np.ndarray) -> bool:
    return bool(np.all(layout.contains(xy, margin=_CLEARANCE))
                and np.all(boxes.clearance(xy) >= _CLEARANCE))


def _widest_offset(frame: LineFrame, boxes: Boxes, layout: Layout, t: np.ndarray,
                   shape: np.ndarray, side: float, cap: float = 3.0) -> float:
    """Largest amplitude A such that the path ``side * A * shape(t)`` stays clear."""
    lo, hi = 0.0, cap
    if _free(boxes, layout, frame.world(t, side * hi * shape)):
        return hi
    for _ in range(30):  # bisection to well under a millimetre
        mid = 0.5 * (lo + hi)
        if _free(boxes, layout, frame.world(t, side * mid * shape)):
            lo = mid
        else:
            hi = mid
    return lo


def _room_on_side(frame: LineFrame, boxes: Boxes, layout: Layout, t: np.ndarray,
                  shape: np.ndarray) -> float:
    """+1 or -1: the side of the line with more free room.

    (decision) Within 10 cm of a tie (a person in the middle of a corridor) the persona keeps
    to its right, as people passing one another do, so that its strokes of one pair agree.
    """
    left = _widest_offset(frame, boxes, layout, t, shape, +1.0)
    right = _widest_offset(frame, boxes, layout, t, shape, -1.0)
    if abs(left - right) < 0.10:
        return -1.0
    return 1.0 if left > right else -1.0


def _front_curve(frame: LineFrame, boxes: Boxes, layout: Layout, sc: Scenario,
                 rng: np.random.Generator, t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Lateral offsets and speeds of a front-curve stroke."""
    t_h, l_h = frame.local(np.asarray(sc.human))
    facing = np.array([np.cos(sc.human[2]), np.sin(sc.human[2])])
    radius = 1.0 + rng.normal(0.0, 0.04)  # passes the human at about 1.0 m
    width = 1.3 + rng.normal(0.0, 0.08)  # m, how gradually the curve bends
    taper = _smoothstep(t / 0.6) * _smoothstep((frame.length - t) / 0.6)
    bump = np.exp(-(((t - t_h) / width) ** 2)) * taper

    def offsets(side: float) -> np.ndarray:
        return (l_h + side * radius) * bump

    if abs(facing @ frame.n) > 0.3:  # pass on the side the human faces
        front = float(np.sign(facing @ frame.n))
    else:  # facing along the path: a person passes, every time, on the roomier side
        front = _room_on_side(frame, boxes, layout, t, bump)
    candidates = [front, -front]
    side = next((s for s in candidates if _free(boxes, layout, frame.world(t, offsets(s)))),
                None)
    if side is not None:
        lat = offsets(side)
    else:  # (decision) less room than the preferred distance on both sides (a person in the
        # middle of a corridor): pass on the preferred side as wide as the walls allow
        side = front
        lat = side * (_widest_offset(frame, boxes, layout, t, bump, side) - 0.02) * bump
    d_h = np.hypot(t - t_h, lat - l_h)
    v_far = 0.20 + rng.normal(0.0, 0.01)
    v_near = 0.12 + rng.normal(0.0, 0.008)
    speed = v_near + (v_far - v_near) * _smoothstep((d_h - radius) / 1.2)
    return lat, speed


def _wall_follow(frame: LineFrame, boxes: Boxes, layout: Layout, sc: Scenario,
                 rng: np.random.Generator, t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Lateral offsets and speeds of a wall-follow stroke."""
    _, l_h = frame.local(np.asarray(sc.human))
    ramp = min(1.0, frame.length / 4)
    shape = _smoothstep(t / ramp) * _smoothstep((frame.length - t) / ramp)
    facing = np.array([np.cos(sc.human[2]), np.sin(sc.human[2])])
    if abs(l_h) > 0.2:  # the human stands off the line: keep to the other side
        side = -float(np.sign(l_h))
    elif abs(facing @ frame.n) > 0.3:  # (decision) on the line, facing across: behind them
        side = -float(np.sign(facing @ frame.n))
    else:
        side = _room_on_side(frame, boxes, layout, t, shape)
    amp = _widest_offset(frame, boxes, layout, t, shape, side) - abs(rng.normal(0.0, 0.02))
    speed = np.full_like(t, 0.235 + rng.normal(0.0, 0.008))
    return side * amp * shape, speed


_SHAPES: dict[str, Callable] = {"front-curve": _front_curve, "wall-follow": _wall_follow}
PERSONAS = tuple(_SHAPES)


def _draw(layout: Layout, sc: Scenario, shape: Callable, rng: np.random.Generator) -> Stroke:
    """One human-like stroke of a persona for a scenario."""
    boxes = Boxes.from_layout(layout)
    start = np.asarray(sc.robot_start[:2]) + rng.normal(0.0, 0.04, 2)
    goal = np.asarray(sc.goal) + rng.normal(0.0, 0.06, 2)
    frame = LineFrame.between(start, goal)
    length = frame.length
    # Uneven spacing: a mouse sampled at ~20 Hz while the hand's speed varies.
    spacing = rng.gamma(4.0, 0.035 / 4.0, size=int(length / 0.01) + 50)
    t = np.concatenate([[0.0], np.cumsum(spacing)])
    t = np.append(t[t < length], length)
    lat, speed = shape(frame, boxes, layout, sc, rng, t)
    # Hand wobble (slow, ~1 cm) and sensor noise (~2 mm), zero at the start point.
    wave = rng.uniform(0.6, 1.6)
    wobble = 0.01 * np.sin(2 * np.pi * t / wave + rng.uniform(0, 2 * np.pi))
    lat = lat + (wobble - wobble[0]) * _smoothstep(t / 0.3) + rng.normal(0.0, 0.002, len(t))
    xy = frame.world(t, lat)
    speed = np.clip(speed + rng.normal(0.0, 0.002, len(t)), SPEED_MIN, SPEED_MAX)
    pts = np.column_stack([np.round(xy, 4), np.round(speed, 4)])
    return Stroke(layout=layout.name, scenario=sc.id, points=pts.tolist(), view="overview")


def persona_strokes(name: str, layout: str | Layout, *, seed: int = 0,
                    scenarios: list[int] | None = None) -> list[Stroke]:
    """3-5 accepted strokes per scenario drawn by persona ``name``.

    Like a participant, a persona redraws a stroke the processing rejects (at most 20 times).
    """
    if name not in _SHAPES:
        raise ValueError(f"unknown persona {name!r}; available: {', '.join(PERSONAS)}")
    layout = layout if isinstance(layout, Layout) else get_layout(layout)
    rng = np.random.default_rng([seed, PERSONAS.index(name), sum(map(ord, layout.name))])
    ids = range(len(layout.scenarios)) if scenarios is None else scenarios
    strokes = []
    for sid in ids:
        sc = layout.scenario(sid)
        for _ in range(int(rng.integers(3, 6))):
            for _attempt in range(_MAX_REDRAWS):
                stroke = _draw(layout, sc, _SHAPES[name], rng)
                try:
                    process_stroke(stroke)
                except DemoRejected:
                    continue
                strokes.append(stroke)
                break
            else:
                raise RuntimeError(f"persona {name!r} could not draw an accepted stroke for "
                                   f"{layout.name} scenario {sid}")
    return strokes
