"""Layouts: the static world of a study environment, loaded from data files.

A layout is a JSON file in ``sim/layouts/`` (or any path) with:

- ``bounds``: ``[xmin, ymin, xmax, ymax]`` of the walkable floor, metres, layout frame.
- ``obstacles``: boxes ``{name, kind: wall|furniture, center: [x, y], size: [sx, sy], yaw}``.
  Every obstacle is one ``O_i`` of the observation (closest distance and bearing).
- ``scenarios``: exactly the study's human position–orientation pairs, numbered ``0..n-1``, each
  with ``human: [x, y, yaw]``, ``robot_start: [x, y, yaw]`` and ``goal: [x, y]``.
- ``decisions`` (optional): every dimension the file invents (the paper gives none of its
  layouts' measures), each with its reason, so that a reader knows what is the paper's and what
  is navstudy's.

A new environment is a new data file; it is validated on load and a bad file raises
:class:`LayoutError` naming the file and the field. Files in the directories listed in
``NAVSTUDY_LAYOUT_DIR`` (``os.pathsep``-separated) appear beside the shipped ones everywhere
(env, CLI, API, scene) with no code change. Every layout has a :attr:`Layout.content_hash`, stored
with the demonstrations and policies made in it, so that a changed file is never mixed with the
old one.
"""

from __future__ import annotations

import hashlib
import json
import math
import os
from dataclasses import dataclass
from functools import cache, cached_property
from pathlib import Path
from typing import Literal

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, ValidationError, model_validator

from sim.files import read_json_file

LAYOUT_DIR = Path(__file__).parent / "layouts"
LAYOUT_DIR_ENV = "NAVSTUDY_LAYOUT_DIR"

Vec2 = tuple[float, float]
Pose = tuple[float, float, float]


class LayoutError(ValueError):
    """A layout file or layout name is invalid."""


class _Obstacle(BaseModel):
    model_config = ConfigDict(extra="forbid")
    name: str = Field(min_length=1)
    kind: Literal["wall", "furniture"]
    center: Vec2
    size: Vec2
    yaw: float = 0.0
    height: float = Field(default=1.0, gt=0.0)  # only drawn; the world is planar

    @model_validator(mode="after")
    def _positive(self) -> _Obstacle:
        if min(self.size) <= 0.0:
            raise ValueError(f"obstacle {self.name!r}: size must be positive, got {self.size}")
        return self


class _Scenario(BaseModel):
    model_config = ConfigDict(extra="forbid")
    id: int = Field(ge=0)
    color: str = "#888888"
    label: str = ""
    human: Pose
    robot_start: Pose
    goal: Vec2


class _LayoutFile(BaseModel):
    model_config = ConfigDict(extra="forbid")
    name: str = Field(pattern=r"^[a-z][a-z0-9_-]*$")
    description: str = ""
    bounds: tuple[float, float, float, float]
    obstacles: list[_Obstacle] = Field(min_length=1)
    scenarios: list[_Scenario] = Field(min_length=1)
    decisions: dict[str, str] = Field(default_factory=dict)

    @model_validator(mode="after")
    def _consistent(self) -> _LayoutFile:
        x0, y0, x1, y1 = self.bounds
        if not (x1 > x0 and y1 > y0):
            raise ValueError(f"bounds must be [xmin, ymin, xmax, ymax], max > min: {self.bounds}")
        ids = [s.id for s in self.scenarios]
        if ids != list(range(len(ids))):
            raise ValueError(f"scenarios must be numbered 0..{len(ids) - 1} in order, got {ids}")
        names = [o.name for o in self.obstacles]
        if len(set(names)) != len(names):
            raise ValueError(f"obstacle names must be unique, got {names}")
        for s in self.scenarios:
            for what, xy in (("human", s.human[:2]), ("robot_start", s.robot_start[:2]),
                             ("goal", s.goal)):
                if not (x0 <= xy[0] <= x1 and y0 <= xy[1] <= y1):
                    raise ValueError(f"scenario {s.id}: {what} {list(xy)} lies outside the "
                                     f"bounds {list(self.bounds)}")
        return self


@dataclass(frozen=True)
class Scenario:
    """One human position–orientation pair with its robot start and goal."""

    id: int
    color: str
    label: str
    human: Pose
    robot_start: Pose
    goal: Vec2


@dataclass(frozen=True, eq=False)
class Layout:
    """A validated layout with its obstacles as arrays for vectorised geometry.

    Attributes:
        name: layout name (file stem).
        bounds: ``(xmin, ymin, xmax, ymax)`` of the walkable floor in metres.
        obstacle_names / obstacle_kinds: per obstacle, in observation order.
        box_center: ``(M, 2)`` box centres. box_half: ``(M, 2)`` half extents.
        box_yaw: ``(M,)`` box yaw in radians. box_height: ``(M,)`` drawn heights.
        scenarios: the human position–orientation pairs, index = scenario id.
    """

    name: str
    description: str
    bounds: tuple[float, float, float, float]
    obstacle_names: tuple[str, ...]
    obstacle_kinds: tuple[str, ...]
    box_center: np.ndarray
    box_half: np.ndarray
    box_yaw: np.ndarray
    box_height: np.ndarray
    scenarios: tuple[Scenario, ...]
    decisions: tuple[tuple[str, str], ...] = ()  # (what, why) for every invented dimension

    @cached_property
    def content_hash(self) -> str:
        """SHA-256 of the canonical JSON of :meth:`to_dict` (walls, bounds, scenarios): two
        files describe the same world exactly when their hashes are equal."""
        text = json.dumps(self.to_dict(), sort_keys=True, separators=(",", ":"))
        return hashlib.sha256(text.encode()).hexdigest()

    @property
    def n_obstacles(self) -> int:
        return len(self.obstacle_names)

    @property
    def diagonal(self) -> float:
        x0, y0, x1, y1 = self.bounds
        return math.hypot(x1 - x0, y1 - y0)

    def scenario(self, index: int) -> Scenario:
        """Return scenario ``index`` or raise a :class:`LayoutError` listing the valid ones."""
        if isinstance(index, bool) or not isinstance(index, int | np.integer) or not (
            0 <= index < len(self.scenarios)
        ):
            raise LayoutError(
                f"layout {self.name!r} has scenarios 0..{len(self.scenarios) - 1}; got {index!r}"
            )
        return self.scenarios[int(index)]

    def contains(self, xy: np.ndarray, margin: float = 0.0) -> np.ndarray:
        """Whether points ``(..., 2)`` lie inside the bounds shrunk by ``margin``."""
        x0, y0, x1, y1 = self.bounds
        xy = np.asarray(xy, dtype=np.float64)
        return ((xy[..., 0] >= x0 + margin) & (xy[..., 0] <= x1 - margin)
                & (xy[..., 1] >= y0 + margin) & (xy[..., 1] <= y1 - margin))

    def to_dict(self) -> dict:
        """Plain-JSON description: walls, bounds, scenarios (metres, radians)."""
        return {
            "name": self.name,
            "description": self.description,
            "bounds": list(self.bounds),
            "obstacles": [
                {"name": n, "kind": k, "center": c.tolist(), "size": (2 * h).tolist(),
                 "yaw": float(y), "height": float(z)}
                for n, k, c, h, y, z in zip(self.obstacle_names, self.obstacle_kinds,
                                            self.box_center, self.box_half, self.box_yaw,
                                            self.box_height, strict=True)
            ],
            "scenarios": [
                {"id": s.id, "color": s.color, "label": s.label,
                 "human": {"x": s.human[0], "y": s.human[1], "yaw": s.human[2]},
                 "robot_start": {"x": s.robot_start[0], "y": s.robot_start[1],
                                 "yaw": s.robot_start[2]},
                 "goal": {"x": s.goal[0], "y": s.goal[1]}}
                for s in self.scenarios
            ],
            "decisions": dict(self.decisions),
        }


def _format_validation(err: ValidationError) -> str:
    parts = []
    for e in err.errors():
        loc = ".".join(str(p) for p in e["loc"]) or "<file>"
        parts.append(f"{loc}: {e['msg']}")
    return "; ".join(parts)


def parse_layout(data: dict, *, source: str = "<dict>") -> Layout:
    """Validate a layout given as a dict and build a :class:`Layout`."""
    try:
        spec = _LayoutFile.model_validate(data)
    except ValidationError as err:
        raise LayoutError(f"invalid layout {source}: {_format_validation(err)}") from None
    obs = spec.obstacles
    return Layout(
        name=spec.name,
        description=spec.description,
        bounds=tuple(float(b) for b in spec.bounds),
        obstacle_names=tuple(o.name for o in obs),
        obstacle_kinds=tuple(o.kind for o in obs),
        box_center=np.array([o.center for o in obs], dtype=np.float64),
        box_half=np.array([o.size for o in obs], dtype=np.float64) / 2.0,
        box_yaw=np.array([o.yaw for o in obs], dtype=np.float64),
        box_height=np.array([o.height for o in obs], dtype=np.float64),
        scenarios=tuple(Scenario(s.id, s.color, s.label, tuple(s.human), tuple(s.robot_start),
                                 tuple(s.goal)) for s in spec.scenarios),
        decisions=tuple(spec.decisions.items()),
    )


def load_layout_file(path: str | Path) -> Layout:
    """Load and validate a layout JSON file."""
    path = Path(path)
    data = read_json_file(path, "layout", LayoutError)
    if not isinstance(data, dict):
        raise LayoutError(f"invalid layout {path}: the top level must be a JSON object")
    layout = parse_layout(data, source=str(path))
    if layout.name != path.stem:
        raise LayoutError(f"invalid layout {path}: name {layout.name!r} must match the file name")
    return layout


def layout_dirs() -> list[Path]:
    """Where layouts are looked up: the shipped directory, then ``NAVSTUDY_LAYOUT_DIR``'s."""
    extra = [Path(p) for p in os.environ.get(LAYOUT_DIR_ENV, "").split(os.pathsep) if p]
    for d in extra:
        if not d.is_dir():
            raise LayoutError(f"{LAYOUT_DIR_ENV} names {d}, which is not a directory")
    return [LAYOUT_DIR, *extra]


def layout_files() -> dict[str, Path]:
    """Every available layout's file, by name.

    Decision: a file in ``NAVSTUDY_LAYOUT_DIR`` may not reuse a name already taken (a shipped
    layout or one in an earlier directory): it would silently change the world of every study
    that uses the name. It is refused with both paths in the message.
    """
    found: dict[str, Path] = {}
    for d in layout_dirs():
        for path in sorted(d.glob("*.json")):
            if path.stem in found:
                raise LayoutError(f"layout {path.stem!r} is defined twice: {found[path.stem]} "
                                  f"and {path}; rename one of them")
            found[path.stem] = path
    return found


def layout_names() -> list[str]:
    """Names of the available layouts (shipped, and in ``NAVSTUDY_LAYOUT_DIR``)."""
    return sorted(layout_files())


def get_layout(name: str) -> Layout:
    """Return an available layout by name (cached per file version), or raise
    :class:`LayoutError`."""
    files = layout_files()
    if not isinstance(name, str) or name not in files:
        raise LayoutError(f"unknown layout {name!r}; available: {', '.join(sorted(files))}")
    path = files[name]
    return _load_cached(str(path), path.stat().st_mtime_ns)


@cache
def _load_cached(path: str, mtime_ns: int) -> Layout:
    return load_layout_file(path)


def layout_hash(layout: str | Layout) -> str:
    """The content hash of a layout name or :class:`Layout`."""
    return resolve_layout(layout).content_hash


def resolve_layout(layout: str | Layout) -> Layout:
    """Accept a layout name or a :class:`Layout`."""
    return layout if isinstance(layout, Layout) else get_layout(layout)
