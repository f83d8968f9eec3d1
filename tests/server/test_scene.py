"""Unit tests of the participant scene that need no browser: the scene's arithmetic, identity,
progress, the episode player, and the scene server's port check."""

from __future__ import annotations

import contextlib
import math
import socket
from pathlib import Path

import numpy as np
import pytest
import viser

from demos.personas import persona_strokes
from demos.processing import SPEED_MAX, SPEED_MIN
from server.db import session_scope
from server.migrate import upgrade
from server.scene import EpisodePlayer, ScenePortError, SceneServer
from server.scene.demo_progress import load_demo_progress
from server.scene.identity import VISER_VERSION, token_from_path, websocket_path
from server.scene.scene_math import (
    PANEL_PX,
    SPEED_KEYS,
    camera_preset,
    interpolate_poses,
    majority_view,
    path_segments,
    project_ndc,
    ray_direction_floor,
    ray_floor,
    speed_rgb,
)
from server.scene.screens import INSTRUCTIONS_TEXT
from server.services import demos, participants, studies, surveys
from server.settings import Settings
from sim.layout import get_layout


# -- the scene's arithmetic -----------------------------------------------------------------
def test_ray_floor_projects_a_drag_plane_point_onto_the_floor() -> None:
    cam = np.array([4.0, -3.0, 6.0])
    floor_point = np.array([1.0, 1.0, 0.0])
    through = cam + 0.4 * (floor_point - cam)  # a point on the ray, off the floor
    np.testing.assert_allclose(ray_floor(cam, through), [1.0, 1.0])
    assert ray_floor(cam, cam + np.array([1.0, 0.0, 0.0])) is None  # parallel to the floor
    assert ray_direction_floor(cam, np.array([0.0, 0.0, 1.0])) is None  # behind the camera


def test_speed_keys_span_the_participant_range() -> None:
    assert SPEED_KEYS == {"1": 0.10, "2": 0.15, "3": 0.20, "4": 0.25}
    assert (min(SPEED_KEYS.values()), max(SPEED_KEYS.values())) == (SPEED_MIN, SPEED_MAX)
    assert "(1 = 0.10 m/s, slow ... 4 = 0.25 m/s, fast)" in INSTRUCTIONS_TEXT


def test_speed_colours_and_segments() -> None:
    np.testing.assert_array_equal(speed_rgb(0.10), [40, 90, 230])
    np.testing.assert_array_equal(speed_rgb(0.25), [220, 40, 30])
    np.testing.assert_array_equal(speed_rgb(0.5), speed_rgb(0.25))  # clipped
    seg, col = path_segments(np.array([[0, 0, 0.1], [1, 0, 0.1], [2, 0, 0.25]]))
    assert seg.shape == (2, 2, 3) and col.shape == (2, 2, 3) and col.dtype == np.uint8
    np.testing.assert_array_equal(col[1, 1], speed_rgb(0.25))


def test_pose_interpolation_turns_the_short_way() -> None:
    poses = np.array([[0, 0, 3.0], [1, 0, -3.0]])  # crosses +-pi: must turn the short way
    mid = interpolate_poses(poses, 0.2, np.array([0.1]))[0]
    assert mid[0] == pytest.approx(0.5)
    assert abs(math.remainder(mid[2] - math.pi, 2 * math.pi)) < 0.2


@pytest.mark.parametrize("width, height", [(1024, 640), (1280, 800)])
@pytest.mark.parametrize("name", ["corridor", "room"])
def test_presets_frame_the_floor_person_and_goal_beside_the_panel(name, width, height) -> None:
    layout = get_layout(name)
    x0, y0, x1, y1 = layout.bounds
    for sc in layout.scenarios:
        pts = np.array([(x, y, 0.0) for x in (x0, x1) for y in (y0, y1)]
                       + [(*sc.human[:2], 1.6), (*sc.goal, 0.4), (*sc.robot_start[:2], 0.1)])
        for view in ("top", "overview"):
            cam = camera_preset(view, layout, sc, aspect=width / height, width_px=width)
            ndc = project_ndc(np.array(cam.position), np.array(cam.look_at), pts,
                              math.radians(75.0), width / height)
            px = (ndc[:, 0] + 1) / 2 * width
            assert px.min() > 0 and px.max() < width - PANEL_PX, (view, sc.id)
            assert np.abs(ndc[:, 1]).max() < 1.0


def test_camera_presets() -> None:
    layout = get_layout("corridor")
    sc = layout.scenario(0)
    top = camera_preset("top", layout, sc)
    assert top.position[2] > 3 and top.look_at[1] == pytest.approx(1.1, abs=0.01)
    # the floor's centre (4.0) sits left of the screen's centre, beside the panel
    assert top.look_at[0] > 4.0 and top.position[0] == pytest.approx(top.look_at[0])
    eye = camera_preset("human", layout, sc)
    assert eye.position[0] == pytest.approx(sc.human[0]) and eye.position[2] == 1.6
    assert eye.position[1] == pytest.approx(sc.human[1] + 0.25)  # in front of the face
    assert eye.look_at[1] > eye.position[1]  # scenario 0 faces +y
    with pytest.raises(ValueError, match="unknown view"):
        camera_preset("sideways", layout, sc)
    assert majority_view(["top", "overview", "top", None]) == "top"


# -- identity -------------------------------------------------------------------------------
def test_token_from_path() -> None:
    assert token_from_path("/p/AbC_-123456789") == "AbC_-123456789"
    assert token_from_path("/p/AbC_-123456789/?x=1") == "AbC_-123456789"
    for bad in (None, "", "/", "/p/", "/p/short", "/q/AbC_-123456789", "/p/a/b/c/d/e/f/g"):
        assert token_from_path(bad) is None


def test_websocket_path_private_api_is_there() -> None:
    """viser is pinned: the private attributes ``websocket_path`` reads exist."""
    assert viser.__version__ == VISER_VERSION
    server = viser.ViserServer(host="127.0.0.1", port=0, verbose=False)
    try:
        assert isinstance(server._websock_server._live_connections, dict)

        class Absent:
            client_id = 10_000

        assert websocket_path(server, Absent()) is None  # not connected: no path, no error
    finally:
        server.stop()


# -- progress -------------------------------------------------------------------------------
@pytest.fixture
def settings(tmp_path: Path) -> Settings:
    s = Settings(data_dir=tmp_path, database_url=None, redis_url=None)
    upgrade(s.db_url)
    return s


def test_progress_comes_from_kept_demos_and_answers(settings: Settings) -> None:
    strokes = persona_strokes("wall-follow", "corridor", scenarios=[0])
    with session_scope(settings.db_url) as db:
        study = studies.create_study(db, name="progress", actor="test")
        p, _ = participants.create_participant(db, study_id=study.id, actor="test")
        pr = load_demo_progress(db, p)
        assert pr.current == ("corridor", 0) and pr.label() == "corridor, pair 1 of 4, demo 1 of 3"
        for st in strokes[:3]:
            demos.submit_demo(db, participant=p, stroke=st)
        d = demos.submit_demo(db, participant=p, stroke=strokes[0])
        demos.set_kept(db, demo=d, kept=False, actor="test")  # a discarded demo does not count
        pr = load_demo_progress(db, p)
        assert pr.current == ("corridor", 1) and pr.demos_done == 3
        assert pr.percent == pytest.approx(100 * 3 / 24)
        assert pr.label() == "corridor, pair 2 of 4, demo 1 of 3"
        assert not pr.finished and len(pr.plan.steps) == 8
        surveys.submit_answers(db, participant=p, questionnaire="demo_interface",
                               answers={"comfortable_interaction": 3, "intuitive_drawing": 3,
                                        "liked_environments": 3})
        assert load_demo_progress(db, p).questionnaire_done


# -- episode player -------------------------------------------------------------------------
class _Node:
    def __init__(self) -> None:
        self.history: list = []
        self.position, self.wxyz = (0.0, 0.0, 0.0), (1.0, 0, 0, 0)

    def __setattr__(self, name: str, value: object) -> None:
        super().__setattr__(name, value)
        if name == "position":
            self.history.append(value)


class _Scene:
    def __init__(self) -> None:
        self.trails: list[int] = []

    def add_line_segments(self, name: str, points: np.ndarray, colors: object,
                          **_: object) -> None:
        self.trails.append(len(points))


class _Client:
    def __init__(self) -> None:
        self.scene, self.flushes, self.atomics = _Scene(), 0, 0

    @contextlib.contextmanager
    def atomic(self):
        self.atomics += 1
        yield

    def flush(self) -> None:
        self.flushes += 1


def test_episode_player_plays_the_whole_trajectory_in_order() -> None:
    poses = np.column_stack([np.linspace(0, 1, 11), np.zeros(11), np.zeros(11)])  # 2 s
    client, node = _Client(), _Node()
    done: list[bool] = []
    player = EpisodePlayer(client, node, poses, 0.2, fps=20, time_scale=4.0, trail="/t",
                           on_done=done.append)
    assert player.duration == pytest.approx(2.0)
    times = player.frame_times()
    assert times[-1] == pytest.approx(2.0) and len(times) == 11  # 2 s at 4x, 20 fps
    player.start().join(timeout=10)
    assert done == [True] and player.finished
    xs = [p[0] for p in node.history[1:]]  # [0] is the constructor's
    assert xs == sorted(xs) and xs[-1] == pytest.approx(1.0)
    assert client.flushes == client.atomics == len(times)
    assert client.scene.trails[-1] == 10  # the full trail at the end


def test_episode_player_stops_early_and_checks_its_input() -> None:
    poses = np.zeros((100, 3))
    done: list[bool] = []
    player = EpisodePlayer(_Client(), _Node(), poses, 0.2, on_done=done.append).start()
    player.stop()
    player.join(timeout=5)
    assert done == [False] and not player.running
    with pytest.raises(ValueError, match="shape"):
        EpisodePlayer(_Client(), _Node(), np.zeros((5, 2)), 0.2)


# -- the scene server -----------------------------------------------------------------------
def test_scene_server_refuses_a_busy_port(settings: Settings) -> None:
    with socket.socket() as busy:
        busy.bind(("127.0.0.1", 0))
        busy.listen()
        port = busy.getsockname()[1]
        with pytest.raises(ScenePortError, match=f"scene port {port} on 127.0.0.1"):
            SceneServer(settings, port=port).start()
    with SceneServer(settings, port=0) as scene:
        assert scene.port > 0 and scene.server is not None
        assert scene.server.get_host() == "127.0.0.1"
