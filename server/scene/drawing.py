"""Drawing a path with a speed profile on the floor of one client's scene.

A drag on the floor box draws a stroke (viser node drag events, ~20 Hz); a plain click adds a
waypoint (for trackpads). Several strokes and waypoints join into one path; Undo removes the last
one. Every point carries the speed chosen at that moment (slider between strokes, keys 1-4 during
a drag) and the camera preset it was drawn in. The path is shown coloured by speed.
"""

from __future__ import annotations

import threading
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
import viser

from server.scene.scene_math import (
    band_mesh,
    majority_view,
    path_segments,
    ray_direction_floor,
    ray_floor,
)
from sim.layout import Layout
from sim.robot import ROBOT_RADIUS

MIN_SPACING = 0.01  # m; pointer jitter below this adds no point
PATH_NAME = "/drawing/path"
BAND_NAME = "/drawing/band"
BAND_COLOR = (70, 110, 200)


@dataclass
class _Piece:
    """One drag stroke or one waypoint click."""

    points: list[tuple[float, float, float]] = field(default_factory=list)
    views: list[str | None] = field(default_factory=list)


class Drawing:
    """The path a participant draws for one scenario.

    Args:
        client: the participant's viewer.
        floor: the floor box that receives drag events.
        layout: points outside its bounds are rejected.
        speed: initial speed in m/s.
        view: returns the current camera preset name (recorded per point).
        on_change: called after the path changed (from viser's event loop or a GUI thread).
    """

    def __init__(self, client: viser.ClientHandle, floor: viser.BoxHandle, layout: Layout, *,
                 speed: float, view: Callable[[], str | None],
                 on_change: Callable[[], None] | None = None) -> None:
        self.client, self.floor, self.layout = client, floor, layout
        self.speed = speed
        self._view, self._on_change = view, on_change
        self._pieces: list[_Piece] = []
        self._active: _Piece | None = None
        self._lock = threading.Lock()  # drag events (event loop) vs buttons (thread pool)
        self.enabled = False
        self.rejected_points = 0  # pointer positions off the floor, ignored
        self._render_lock = threading.Lock()
        self._line: viser.LineSegmentsHandle | None = None
        self._band: viser.MeshHandle | None = None
        self._end: viser.IcosphereHandle | None = None

    # -- enabling ----------------------------------------------------------------------------
    def enable(self) -> None:
        if self.enabled:
            return
        self.floor.on_drag(self._on_drag)
        self.client.scene.on_click()(self._on_click)
        self.enabled = True

    def disable(self) -> None:
        """Stop listening to the pointer (during replay): the client stops sending drags."""
        if not self.enabled:
            return
        self.enabled = False
        self.floor.remove_drag_callback(self._on_drag)
        self.client.scene.remove_click_callback(self._on_click)
        with self._lock:
            self._active = None

    # -- the path ----------------------------------------------------------------------------
    def points(self) -> np.ndarray:
        """All points ``(N, 3)`` as ``[x, y, speed]``."""
        with self._lock:
            pts = [p for piece in self._pieces for p in piece.points]
        return np.asarray(pts, np.float64).reshape(-1, 3)

    @property
    def dragging(self) -> bool:
        """Whether a drag stroke is in progress (between its start and end events)."""
        with self._lock:
            return self._active is not None

    def view(self) -> str | None:
        """The camera preset most points were drawn in."""
        with self._lock:
            return majority_view([v for piece in self._pieces for v in piece.views])

    def undo(self) -> None:
        """Remove the last stroke or waypoint."""
        with self._lock:
            if self._pieces:
                self._pieces.pop()
            self._active = None
        self._changed()

    def clear(self) -> None:
        with self._lock:
            self._pieces.clear()
            self._active = None
        self._changed()

    def _add(self, piece: _Piece, xy: np.ndarray) -> bool:
        """Append a floor point to ``piece``; False if it lies off the floor or too close."""
        if not self.layout.contains(xy):
            self.rejected_points += 1
            return False
        if piece.points and np.hypot(xy[0] - piece.points[-1][0],
                                     xy[1] - piece.points[-1][1]) < MIN_SPACING:
            return False
        piece.points.append((round(float(xy[0]), 4), round(float(xy[1]), 4),
                             round(self.speed, 4)))
        piece.views.append(self._view())
        return True

    # -- pointer events ----------------------------------------------------------------------
    async def _on_drag(self, event: viser.SceneNodeDragEvent) -> None:
        # async: runs on viser's event loop in arrival order (thread-pool callbacks can be
        # reordered), and ordered with the speed hotkeys, which are async too.
        if not self.enabled:
            return
        if event.phase == "start":
            piece = _Piece()
            with self._lock:
                self._pieces.append(piece)
                self._active = piece
                # start_position is the exact hit on the floor's top face.
                self._add(piece, np.asarray(event.start_position[:2], np.float64))
        elif event.phase == "update":
            # end_position lies on a camera-facing plane: project it onto the floor.
            xy = ray_floor(np.asarray(self.client.camera.position), event.end_position)
            with self._lock:
                if self._active is not None and xy is not None:
                    self._add(self._active, xy)
        else:  # "end" (also on cancel, blur, disconnect)
            with self._lock:
                if self._active is not None and not self._active.points:
                    self._pieces.remove(self._active)
                self._active = None
        self._changed()

    def _on_click(self, event: viser.SceneClickEvent) -> None:
        if not self.enabled or event.ray_origin is None or event.ray_direction is None:
            return
        xy = ray_direction_floor(np.asarray(event.ray_origin), np.asarray(event.ray_direction))
        if xy is None:
            return
        piece = _Piece()
        with self._lock:
            if self._add(piece, xy):
                self._pieces.append(piece)
        self._changed()

    # -- display -----------------------------------------------------------------------------
    def render(self) -> None:
        """Show the path coloured by speed (blue slow -> red fast) on a translucent band of the
        robot's width (the floor its body covers), and its end point."""
        pts = self.points()
        scene = self.client.scene
        with self._render_lock:
            # Re-adding a node under the same name replaces it in place (no flicker).
            if len(pts) >= 2:
                seg, col = path_segments(pts)
                self._line = scene.add_line_segments(PATH_NAME, seg, col, thickness=0.04)
                verts, faces = band_mesh(pts, ROBOT_RADIUS)
                self._band = scene.add_mesh_simple(BAND_NAME, verts, faces, color=BAND_COLOR,
                                                   opacity=0.3, side="double", cast_shadow=False,
                                                   receive_shadow=False)
            else:
                for node in (self._line, self._band):
                    if node is not None:
                        node.remove()
                self._line = self._band = None
            if len(pts):
                self._end = scene.add_icosphere("/drawing/end", radius=0.04, color=(20, 20, 20),
                                                position=(pts[-1, 0], pts[-1, 1], 0.03))
            elif self._end is not None:
                self._end.remove()
                self._end = None

    def hide(self) -> None:
        """Remove the drawn path from the scene (the points stay)."""
        with self._render_lock:
            for node in (self._line, self._end, self._band):
                if node is not None:
                    node.remove()
            self._line = self._end = self._band = None

    def _changed(self) -> None:
        self.render()
        if self._on_change is not None:
            self._on_change()
