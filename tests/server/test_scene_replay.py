"""The scene's replay controls and camera arithmetic without a browser: fast-forward and skip
of the episode player, the fine speed step, the path band, the view a camera really is in."""

from __future__ import annotations

import math

import numpy as np
import pytest

from demos.processing import SPEED_MAX, SPEED_MIN
from server.scene import EpisodePlayer
from server.scene.scene_math import (
    band_mesh,
    camera_preset,
    overview_side,
    step_speed,
    turn_head,
    view_of_camera,
)
from sim.layout import get_layout
from tests.server.test_scene import _Client, _Node


def _poses(seconds: float) -> np.ndarray:
    n = int(seconds / 0.2) + 1
    return np.column_stack([np.linspace(0, 1, n), np.zeros(n), np.zeros(n)])


def test_skip_jumps_to_the_end_and_says_so() -> None:
    node, done = _Node(), []
    player = EpisodePlayer(_Client(), node, _poses(60.0), 0.2, trail="/t",
                           on_done=done.append).start()
    player.skip()
    player.join(timeout=5)
    assert done == [True] and player.finished and player.watched == "skipped"
    assert node.history[-1][0] == pytest.approx(1.0)  # the robot stands at the end


def test_fast_forward_plays_to_the_end_in_fewer_frames() -> None:
    def frames(speedup: float) -> tuple[int, str]:
        client = _Client()
        player = EpisodePlayer(client, _Node(), _poses(4.0), 0.2, fps=20, time_scale=4.0)
        player.speedup = speedup
        player.start().join(timeout=10)
        assert player.finished
        return client.flushes, player.watched

    full, watched_full = frames(1.0)
    fast, watched_fast = frames(4.0)
    assert (watched_full, watched_fast) == ("full", "fast")
    assert full == 21 and fast == 6  # 4 s at 4x: 1 s at 20 fps (+ the last pose); 4x faster


def test_fine_speed_steps_stay_in_the_range() -> None:
    assert step_speed(0.15, 1) == 0.16 and step_speed(0.15, -1) == 0.14
    assert step_speed(SPEED_MAX, 1) == SPEED_MAX and step_speed(SPEED_MIN, -1) == SPEED_MIN
    speeds = [0.10]
    for _ in range(20):
        speeds.append(step_speed(speeds[-1], 1))
    assert len(set(speeds)) == 16 and speeds[-1] == SPEED_MAX  # 0.10 ... 0.25 in 0.01 steps


def test_band_is_the_robots_width() -> None:
    verts, faces = band_mesh(np.array([[0, 0, 0.1], [1, 0, 0.1], [2, 0, 0.1]]), 0.176)
    assert verts.shape == (6, 3) and faces.shape == (4, 3)
    np.testing.assert_allclose(sorted(set(np.round(verts[:, 1], 3))), [-0.176, 0.176])
    assert band_mesh(np.array([[0, 0, 0.1]]), 0.176) is None


def test_the_recorded_view_is_the_camera_really_used() -> None:
    layout = get_layout("corridor")
    sc = layout.scenario(0)
    for name in ("overview", "top", "human"):
        cam = camera_preset(name, layout, sc)
        assert view_of_camera(np.array(cam.position), np.array(cam.look_at), layout, sc) == name
    eye = camera_preset("human", layout, sc)
    turned = turn_head(eye.position, eye.look_at, math.radians(90))
    assert view_of_camera(np.array(eye.position), np.array(turned), layout, sc) == "human"
    top = camera_preset("top", layout, sc)
    moved = np.array(top.position) + [3.0, 2.0, -1.0]  # orbited away by the participant
    assert view_of_camera(moved, np.array(top.look_at), layout, sc) == "free"


def test_overview_looks_at_the_persons_front() -> None:
    layout = get_layout("corridor")
    facing_north = next(s for s in layout.scenarios if math.sin(s.human[2]) > 0.9)
    facing_south = next(s for s in layout.scenarios if math.sin(s.human[2]) < -0.9)
    assert overview_side(facing_north) == 1.0 and overview_side(facing_south) == -1.0
    north = camera_preset("overview", layout, facing_north)
    assert north.position[1] > layout.bounds[3]  # from beyond the north edge, facing south
