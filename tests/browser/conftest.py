"""Browser tests of the participant scene: real viser + real Chromium (Playwright), real DB.

The scene server runs in this process (the same :class:`server.scene.SceneServer` that
``navstudy serve`` starts), on a free port, with its own data dir; the test can therefore read
each client's camera to turn floor coordinates into mouse positions. Replays run 4x faster than
real time (``time_scale``) so the suite stays short; participants see real speed.

Software WebGL on 2 cores is slow: a page is ready after ~3 s. Every wait is on an event or a
condition, never a fixed sleep: the canvas, "Connected", a button of this client; the camera
pose the browser reports (:func:`settle_camera`); each drag update reaching the server
(:func:`drag`).
"""

from __future__ import annotations

import itertools
import threading
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest
import viser

from server.db import session_scope
from server.migrate import upgrade
from server.scene import SceneServer
from server.scene.scene_math import (
    SPEED_DOWN_KEY,
    SPEED_KEYS,
    SPEED_UP_KEY,
    step_speed,
)
from server.scene.session import DemoSession
from server.services import participants, studies
from server.services.participants import invite_url
from server.settings import Settings

CHROMIUM = Path("/usr/bin/chromium")
FLAGS = ["--no-sandbox", "--disable-gpu", "--enable-unsafe-swiftshader", "--disable-quic",
         "--no-first-run", "--disable-background-networking", "--disable-component-update",
         "--disable-sync"]
VIEWPORT = {"width": 1024, "height": 640}
ARTIFACTS = Path(__file__).parent / "artifacts"
TIME_SCALE = 4.0

_names = itertools.count(1)


def wait_for(predicate: Callable[[], object], timeout: float = 20.0, what: str = "") -> object:
    """Poll until ``predicate()`` is truthy; fail naming ``what`` after ``timeout`` s."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        value = predicate()
        if value:
            return value
        time.sleep(0.1)
    raise AssertionError(f"timed out after {timeout:.0f} s waiting for {what}")


@dataclass
class Env:
    """A scene server with its settings and data dir."""

    settings: Settings
    scene: SceneServer

    def participant(self, *, consent: bool = False, demos_per_scenario: int = 3
                    ) -> tuple[int, int, str]:
        """A new study with one participant: (study id, participant id, invite URL)."""
        with session_scope(self.settings.db_url) as db:
            study = studies.create_study(db, name=f"browser study {next(_names)}",
                                      demos_per_scenario=demos_per_scenario, actor="test")
            p, token = participants.create_participant(db, study_id=study.id, actor="test")
            if consent:
                participants.record_consent(db, participant=p)
            return study.id, p.id, invite_url(self.settings, token)

    def session(self, participant_id: int, state: str | None = None) -> DemoSession:
        """The live scene session of a participant (waits until it is in ``state``)."""
        def find() -> DemoSession | None:
            for s in self.scene.session_of(participant_id):
                if state is None or s.state == state:
                    return s
            return None
        return wait_for(find, what=f"a session of participant {participant_id} in {state}")


@pytest.fixture(scope="session")
def browser() -> Iterator[object]:
    if not CHROMIUM.exists():
        pytest.skip(f"{CHROMIUM} is missing (apt-get install chromium)")
    sync_api = pytest.importorskip("playwright.sync_api",
                                   reason="playwright is not installed (pip install playwright)")
    with sync_api.sync_playwright() as pw:
        # launch() (not a persistent context) starts from a fresh temporary user-data dir,
        # and each test gets its own context, so nothing is shared between tests.
        b = pw.chromium.launch(executable_path=str(CHROMIUM), headless=True, args=FLAGS)
        yield b
        b.close()


@pytest.fixture(scope="session")
def env(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Env]:
    data_dir = tmp_path_factory.mktemp("scene") / "data"
    data_dir.mkdir()
    mp = pytest.MonkeyPatch()
    mp.setenv("NAVSTUDY_DATA_DIR", str(data_dir))
    settings = Settings(data_dir=data_dir, database_url=None, redis_url=None)
    upgrade(settings.db_url)
    scene = SceneServer(settings, port=0, time_scale=TIME_SCALE).start()
    settings = settings.model_copy(update={"scene_url": scene.url})
    yield Env(settings, scene)
    scene.stop()
    mp.undo()


@pytest.fixture
def context(browser):
    ctx = browser.new_context(viewport=VIEWPORT)
    yield ctx
    ctx.close()


def open_scene(page, url: str, button: str | None = None, text: str | None = None) -> None:
    """Load the scene and wait until it is usable (canvas, Connected, our GUI, camera)."""
    page.goto(url)
    try:
        page.wait_for_selector("canvas", timeout=30_000)
        page.get_by_text("Connected").first.wait_for(timeout=30_000)
    except Exception:
        shot(page, "failed_open")
        raise
    if button is not None:
        page.get_by_role("button", name=button).first.wait_for(timeout=30_000)
    if text is not None:
        page.get_by_text(text).first.wait_for(timeout=30_000)


def scroll_to(page, selector: str) -> None:
    """Scroll the element ``selector`` names into view, found when the call runs.

    The dashboard's live sections are replaced by htmx every 2 s (outerHTML), so an element
    handle Playwright resolved a moment earlier can be detached before it is scrolled to.
    """
    found = page.evaluate("s => { const e = document.querySelector(s);"
                          " if (e) e.scrollIntoView({block: 'start'}); return !!e; }", selector)
    assert found, f"no element {selector!r} on the page"


def shot(page, name: str) -> Path:
    ARTIFACTS.mkdir(exist_ok=True)
    path = ARTIFACTS / f"{name}.png"
    page.screenshot(path=str(path))
    return path


class CameraWatch:
    """The camera pose a browser last reported (viser's camera callbacks run only for the
    client's own messages, never for the server's writes)."""

    def __init__(self, client: viser.ClientHandle) -> None:
        self._lock = threading.Lock()
        self.position: np.ndarray | None = None
        self.look_at: np.ndarray | None = None
        client.camera.on_update(self._update)

    def _update(self, camera: viser.CameraHandle) -> None:
        with self._lock:
            self.position, self.look_at = np.array(camera.position), np.array(camera.look_at)

    def at(self, position: tuple, look_at: tuple, tol: float = 1e-3) -> bool:
        with self._lock:
            return (self.position is not None and np.allclose(self.position, position, atol=tol)
                    and np.allclose(self.look_at, look_at, atol=tol))


_watches: dict[int, CameraWatch] = {}


def watch_camera(session: DemoSession) -> CameraWatch:
    """Start recording what the browser reports of its camera (before a view change)."""
    return _watches.setdefault(session.client.client_id, CameraWatch(session.client))


def settle_camera(session: DemoSession, timeout: float = 20.0) -> None:
    """Wait until the browser's camera has arrived at the session's view preset: its smooth
    move is over, so floor points project to the pixels the browser shows them at. (It also
    means the browser has applied every scene message sent before the view change.)"""
    watch = watch_camera(session)
    cam = session.camera_pose
    wait_for(lambda: watch.at(cam.position, cam.look_at), timeout,
             what=f"the camera at the {session.view!r} view")


def project(session: DemoSession, xyz: tuple[float, float, float]) -> tuple[float, float]:
    """Pixel position of a world point in the session's camera (OpenCV convention)."""
    import viser.transforms as tf

    cam = session.client.camera
    R = tf.SO3(np.asarray(cam.wxyz)).as_matrix()
    pc = R.T @ (np.asarray(xyz, np.float64) - np.asarray(cam.position))
    assert pc[2] > 0, f"{xyz} is behind the camera"
    w, h = VIEWPORT["width"], VIEWPORT["height"]
    f = (h / 2) / np.tan(cam.fov / 2)
    return float(w / 2 + f * pc[0] / pc[2]), float(h / 2 + f * pc[1] / pc[2])


def _received(session: DemoSession) -> int:
    """Drag updates the server has taken in: points added plus points refused (off the floor)."""
    return len(session.drawing.points()) + session.drawing.rejected_points


def _press(page, session: DemoSession, key: str) -> None:
    """Press a speed key and wait until the server's drawing speed follows it."""
    fine = {SPEED_DOWN_KEY: -1, SPEED_UP_KEY: 1}
    want = (SPEED_KEYS[key] if key in SPEED_KEYS
            else step_speed(session.drawing.speed, fine[key]))
    page.keyboard.press(key.lower() if key in fine else key)
    wait_for(lambda: session.drawing.speed == want, what=f"the speed {want} of key {key}")


def drag(page, session: DemoSession, waypoints: list[tuple[float, float]],
         keys: dict[int, str] | None = None, step: float = 0.3,
         every_move: str | None = None) -> None:
    """Drag the mouse over the floor through ``waypoints`` (metres), pressing ``keys[i]``
    once the pointer reaches waypoint ``i`` (and ``every_move`` after every pointer move).
    Pointer moves are ~``step`` m apart; each waits until the server has its drag update
    (viser sends them at ~20 Hz), each key until its speed applies, and the release until the
    stroke has ended on the server."""
    keys = keys or {}
    page.mouse.move(*project(session, (*waypoints[0], 0.0)))
    page.mouse.down()
    if 0 in keys:
        _press(page, session, keys[0])
    for i, (a, b) in enumerate(itertools.pairwise(waypoints), start=1):
        n = max(1, int(np.hypot(b[0] - a[0], b[1] - a[1]) / step))
        for k in range(1, n + 1):
            before = _received(session)
            x = a[0] + (b[0] - a[0]) * k / n
            y = a[1] + (b[1] - a[1]) * k / n
            page.mouse.move(*project(session, (x, y, 0.0)))
            wait_for(lambda before=before: _received(session) > before, 10,
                     what="the drag update at the server")
            if every_move is not None:
                _press(page, session, every_move)
        if i in keys:
            _press(page, session, keys[i])
    page.mouse.up()
    wait_for(lambda: not session.drawing.dragging, what="the end of the drag")
