"""The camera of one client: presets, the head turn in the human's eye view, and the view a
camera really is in (what a demonstration records)."""

from __future__ import annotations

import viser

from server.scene.scene_math import CameraPose, camera_preset, view_of_camera
from server.scene.scene_math import turn_head as _turned
from server.scene.stage import Stage


def apply(client: viser.ClientHandle, stage: Stage, name: str) -> CameraPose:
    """Move the client's camera to preset ``name``, framed for its screen; returns the pose."""
    cam = camera_preset(name, stage.layout, stage.scenario, aspect=client.camera.aspect or 1.6,
                        width_px=client.camera.image_width or None)
    with client.atomic():
        client.camera.up_direction = cam.up
        client.camera.position = cam.position
        client.camera.look_at = cam.look_at
    return cam


def turn_head(client: viser.ClientHandle, angle: float) -> None:
    """Look around from where the camera stands (as turning one's head in VR)."""
    client.camera.look_at = _turned(tuple(client.camera.position),
                                    tuple(client.camera.look_at), angle)


def real_view(client: viser.ClientHandle, stage: Stage) -> str:
    """The preset the camera the browser reports is at, or ``free``."""
    cam = client.camera
    return view_of_camera(cam.position, cam.look_at, stage.layout, stage.scenario,
                          aspect=cam.aspect or 1.6, width_px=cam.image_width or None)
