"""The stroke: what a participant draws. One model for the CLI, the REST API and the scene.

JSON form::

    {"layout": "room", "scenario": 0, "points": [[x, y, speed], ...]}

``x, y`` are floor coordinates in metres in the layout frame, ``speed`` the robot speed in m/s
the participant chose at that point (within ``demos.processing.SPEED_MIN`` .. ``SPEED_MAX``).
Optional ``view`` records the camera preset the stroke was drawn in (a follow-up study found the
view changes what people prefer). Optional ``replay`` records how the participant saw the
robot's replay before keeping it: ``full`` (at real speed to the end), ``fast`` (to the end,
partly fast-forwarded) or ``skipped``.

The model only checks the *shape* of the data; whether a stroke is a usable demonstration is
decided by :func:`demos.processing.process_stroke`, which gives reasons a participant can read.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Literal

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, ValidationError


class Stroke(BaseModel):
    """A drawn path with its speed profile."""

    model_config = ConfigDict(extra="forbid")

    layout: str = Field(min_length=1, description="layout name, e.g. 'room'")
    scenario: int = Field(ge=0, description="human position-orientation pair, 0-3")
    points: list[tuple[float, float, float]] = Field(
        description="[x, y, speed] per drawn point: metres in the layout frame, m/s")
    view: str | None = Field(default=None, max_length=32,
                             description="camera preset while drawing (overview, top, human)")
    replay: Literal["full", "fast", "skipped"] | None = Field(
        default=None, description="how the replay was watched before Keep (the scene sets it)")

    def array(self) -> np.ndarray:
        """Points as an ``(N, 3)`` float64 array (empty strokes give shape ``(0, 3)``)."""
        return np.asarray(self.points, dtype=np.float64).reshape(-1, 3)

    def to_json(self) -> str:
        return self.model_dump_json()


class StrokeFileError(ValueError):
    """A stroke file cannot be read as a stroke."""


def load_stroke(path: str | Path) -> Stroke:
    """Read a stroke JSON file, with a clear error for a missing or malformed file."""
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise StrokeFileError(f"stroke file {path} does not exist") from None
    except IsADirectoryError:
        raise StrokeFileError(f"{path} is a directory, not a stroke file") from None
    except (OSError, UnicodeDecodeError) as err:
        raise StrokeFileError(f"{path} cannot be read as a JSON text file ({err})") from None
    try:
        return Stroke.model_validate_json(text)
    except ValidationError as err:
        problems = "; ".join(f"{'.'.join(str(p) for p in e['loc']) or '<file>'}: {e['msg']}"
                             for e in err.errors()[:5])
        raise StrokeFileError(f"{path} is not a stroke ({problems})") from None


def save_stroke(stroke: Stroke, path: str | Path) -> Path:
    """Write a stroke as JSON (pretty, one point per line)."""
    path = Path(path)
    data = stroke.model_dump(exclude_none=True)
    points = ",\n    ".join(json.dumps([round(v, 6) for v in p]) for p in data.pop("points"))
    head = json.dumps(data)[:-1]
    path.write_text(f'{head}, "points": [\n    {points}\n  ]}}\n')
    return path
