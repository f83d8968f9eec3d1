"""`navstudy bench scene`: the participant scene timed in a real browser (Chromium).

Three figures, each from a fresh in-process scene server at real replay speed (time_scale 1):

- invite link -> first drawable frame: ``page.goto`` of a new participant's invite link until the
  drawing screen takes drags, with "I agree" and "Start" clicked the moment they show (reading
  time is the participant's, not the platform's);
- Keep -> "Saved": the click until the notification shows (the stroke processed and committed);
- a hurried participant: every pair of the study's plan (8) x 3 kept demos, drawn at a hand's
  pace of about 1 m/s along a path that swerves around the person (:func:`hurried_strokes`,
  found before the clock starts); the first replay of a pair watched at 4x to its end, the
  others skipped after 2 s; compared with the consent's promise.
"""

from __future__ import annotations

import contextlib
import sys
import tempfile
import threading
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import viser
import viser.transforms as tf

from demos.processing import DemoRejected, process_stroke
from demos.stroke import Stroke
from server.db import session_scope
from server.migrate import upgrade
from server.services import participants, studies
from server.services.participants import invite_url
from server.settings import Settings
from sim.layout import get_layout

CHROMIUM = "/usr/bin/chromium"
FLAGS = ["--no-sandbox", "--disable-gpu", "--enable-unsafe-swiftshader", "--disable-quic",
         "--no-first-run", "--disable-background-networking", "--disable-component-update",
         "--disable-sync"]
VIEWPORT = {"width": 1280, "height": 800}
PROMISE_S = 20 * 60  # the consent text: "about 20-30 minutes"
HAND_SPEED = 1.0  # m/s of the pointer on the floor while drawing
HAND_STEP = 0.3  # m between the pointer positions the bench sends (one drag update each)
DISMISS_WEBGL_NOTICE = """() => {
  const t = [...document.querySelectorAll("*")].find((e) => e.childElementCount === 0 &&
      e.textContent.includes("Software WebGL rendering detected"));
  let n = t;
  while (n && !n.querySelector("button")) { n = n.parentElement; }
  if (n) { n.querySelector("button").click(); }
  return Boolean(n);
}"""
MAX_TRIES = 5  # strokes drawn for one demo before the bench gives up (all rejected)


def _wait(pred, timeout: float = 60.0, what: str = "") -> None:
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if pred():
            return
        time.sleep(0.02)
    raise TimeoutError(f"bench scene: timed out waiting for {what}")


@dataclass
class _Camera:
    """The camera pose the browser last reported for one client."""

    position: np.ndarray | None = None
    look_at: np.ndarray | None = None

    def watch(self, client: viser.ClientHandle) -> None:
        lock = threading.Lock()

        def update(cam: viser.CameraHandle) -> None:
            with lock:
                self.position, self.look_at = np.array(cam.position), np.array(cam.look_at)

        client.camera.on_update(update)

    def at(self, pose) -> bool:
        return (self.position is not None and np.allclose(self.position, pose.position, atol=1e-3)
                and np.allclose(self.look_at, pose.look_at, atol=1e-3))


def _pixel(client: viser.ClientHandle, xy) -> tuple[float, float]:
    cam = client.camera
    rot = tf.SO3(np.asarray(cam.wxyz)).as_matrix()
    pc = rot.T @ (np.array([xy[0], xy[1], 0.0]) - np.asarray(cam.position))
    f = (VIEWPORT["height"] / 2) / np.tan(cam.fov / 2)
    return float(VIEWPORT["width"] / 2 + f * pc[0] / pc[2]), float(
        VIEWPORT["height"] / 2 + f * pc[1] / pc[2])


def _hand(points: np.ndarray, step: float = HAND_STEP) -> np.ndarray:
    """The pointer positions of a hand drawing ``points``: about every ``step`` m, both ends
    kept (the browser's drag updates come at ~20 Hz; a hand moves a few cm between them)."""
    keep = [0]
    for i in range(1, len(points)):
        if np.hypot(*(points[i, :2] - points[keep[-1], :2])) >= step or i == len(points) - 1:
            keep.append(i)
    return points[keep]


def _draw(page, session, points: np.ndarray) -> float:
    """Drag through the pointer positions ``points`` at HAND_SPEED; returns the seconds."""
    t0 = time.monotonic()
    pts = points[:, :2]
    page.mouse.move(*_pixel(session.client, pts[0]))
    page.mouse.down()
    for a, b in zip(pts[:-1], pts[1:], strict=True):
        page.mouse.move(*_pixel(session.client, b))
        page.wait_for_timeout(1000 * float(np.hypot(*(b - a))) / HAND_SPEED)
    page.mouse.up()
    _wait(lambda: not session.drawing.dragging, what="the end of the stroke")
    if len(session.drawing.points()) < 2:
        raise RuntimeError("bench scene: the drag drew no path (is something over the floor?)")
    return time.monotonic() - t0


def _swerve(start: np.ndarray, goal: np.ndarray, human: np.ndarray, side: float, amp: float,
            width: float, speed: float) -> np.ndarray:
    """Points every 5 cm from ``start`` to ``goal``, bulging ``amp`` m sideways (``side``
    +1 left, -1 right of the start-goal line) over ``width`` m around the person."""
    u = (goal - start) / np.linalg.norm(goal - start)
    n = np.array([-u[1], u[0]])
    length = float(np.linalg.norm(goal - start))
    t = np.linspace(0.0, length, max(20, int(length / 0.05)))
    at = float((human - start) @ u)
    x = np.clip(1.0 - np.abs(t - at) / width, 0.0, 1.0)
    bump = x * x * (3 - 2 * x)  # smoothstep: no kink at the ends of the swerve
    xy = start + np.outer(t, u) + np.outer(side * amp * bump, n)
    return np.column_stack([xy, np.full(len(t), speed)])


def hurried_strokes(layout_names: tuple[str, ...] = ("corridor", "room"), *, per_pair: int = 3
                    ) -> dict[tuple[str, int], list[np.ndarray]]:
    """For every pair, ``per_pair`` accepted paths (with the scene's end-at-the-cone rule):
    smooth swerves around the person on the side with more room, the widest first. Found by
    processing candidates (pure), so a change of a layout's pairs needs no stored strokes."""
    out: dict[tuple[str, int], list[np.ndarray]] = {}
    for name in layout_names:
        layout = get_layout(name)
        for sc in layout.scenarios:
            start, goal = np.array(sc.robot_start[:2]), np.array(sc.goal)
            human = np.array(sc.human[:2])
            u = (goal - start) / np.linalg.norm(goal - start)
            lateral = float(np.cross(u, human - start))
            sides = (-np.sign(lateral),) if abs(lateral) > 0.2 else (1.0, -1.0)
            found: list[np.ndarray] = []
            for side in sides:
                for amp in (0.75, 0.85, 0.65, 0.95, 0.55, 1.1, 1.3, 0.45):
                    for width in (2.0, 1.6, 2.5):
                        pts = _hand(_swerve(start, goal, human, float(side), amp, width,
                                            0.22))  # checked as the hand will draw it
                        try:
                            process_stroke(Stroke(layout=name, scenario=sc.id,
                                                  points=pts.tolist(), view="top"),
                                           require_goal=True)
                        except DemoRejected:
                            continue
                        found.append(pts)
                        if len(found) == per_pair:
                            break
                    if len(found) == per_pair:
                        break
                if len(found) == per_pair:
                    break
            if not found:
                raise RuntimeError(f"bench scene: no accepted swerve for {name} pair {sc.id}")
            out[(name, sc.id)] = found
    return out


def bench_scene(*, demos_per_scenario: int = 3) -> dict:
    """Run the three measurements; returns their figures (seconds)."""
    from playwright.sync_api import sync_playwright

    from server.scene import SceneServer

    strokes = hurried_strokes(per_pair=demos_per_scenario)  # before any clock starts
    with tempfile.TemporaryDirectory(prefix="navstudy-bench-scene-") as tmp:
        settings = Settings(data_dir=Path(tmp), database_url=None, redis_url=None)
        upgrade(settings.db_url)
        with contextlib.redirect_stdout(sys.stderr):  # viser's banner: --json prints JSON only
            scene = SceneServer(settings, port=0, time_scale=1.0).start()
        settings = settings.model_copy(update={"scene_url": scene.url})
        try:
            with session_scope(settings.db_url) as db:
                study = studies.create_study(db, name="bench", actor="bench",
                                             demos_per_scenario=demos_per_scenario)
                p, token = participants.create_participant(db, study_id=study.id,
                                                           actor="bench")
                pid, url = p.id, invite_url(settings, token)
            with sync_playwright() as pw:
                browser = pw.chromium.launch(executable_path=CHROMIUM, headless=True,
                                             args=FLAGS)
                try:
                    page = browser.new_context(viewport=VIEWPORT).new_page()
                    return _session(page, scene, pid, url, demos_per_scenario, strokes)
                finally:
                    browser.close()
        finally:
            scene.stop()


def _session(page, scene, pid: int, url: str, per_pair: int,
             strokes: dict[tuple[str, int], list[np.ndarray]]) -> dict:
    t0 = time.monotonic()
    page.goto(url)
    page.get_by_role("button", name="I agree").wait_for(timeout=120_000)
    consent_s = time.monotonic() - t0
    page.get_by_role("button", name="I agree").click()
    page.get_by_role("button", name="Start").click()
    _wait(lambda: any(s.state == "drawing" for s in scene.session_of(pid)), what="drawing")
    page.get_by_role("button", name="Watch replay").wait_for(timeout=60_000)
    drawable_s = time.monotonic() - t0
    # Software WebGL (this machine) puts a notice over the top-left of the scene, where some
    # robot starts lie; a participant's browser with a GPU shows none. Close it.
    page.evaluate(DISMISS_WEBGL_NOTICE)
    (session,) = scene.session_of(pid)
    camera = _Camera()
    camera.watch(session.client)
    keep_saved, drawing, watching, rejected, replay_total = [], 0.0, 0.0, 0, 0.0
    done, tries = 0, {}
    while session.state == "drawing":
        pair = session.pair
        k = tries[pair] = tries.get(pair, -1) + 1  # a rejected stroke: the next one
        if k >= per_pair + MAX_TRIES:
            raise RuntimeError(f"bench scene: {pair} rejected {rejected} strokes; giving up")
        page.get_by_role("button", name="Top-down").click()
        _wait(lambda: session.view == "top" and camera.at(session.camera_pose),
              what="the top-down camera")
        stroke = strokes[pair][k % len(strokes[pair])]
        drawing += _draw(page, session, stroke)
        page.get_by_role("button", name="Watch replay").click()
        _wait(lambda: session.state in ("replay", "rejected"), what="the replay")
        if session.state == "rejected":
            rejected += 1
            page.get_by_role("button", name="Redo").click()
            _wait(lambda: session.state == "drawing", what="drawing after Redo")
            continue
        replay_total += session.demo.summary.duration_s
        t = time.monotonic()
        skip = k > 0  # the first replay of a pair watched (at 4x), the others skipped
        button = "Skip to the end" if skip else "4×"
        if skip:
            page.wait_for_timeout(2000)
        page.get_by_role("button", name=button, exact=True).dispatch_event("click")
        _wait(lambda: session.state == "review", timeout=120, what="the end of the replay")
        watching += time.monotonic() - t
        t = time.monotonic()
        page.get_by_role("button", name="Keep").click()
        page.get_by_text("Your demonstration is saved.").first.wait_for(timeout=60_000)
        keep_saved.append(time.monotonic() - t)
        done += 1
        _wait(lambda: session.state in ("drawing", "questionnaire"), what="the next demo")
    total = time.monotonic() - t0
    ks = np.array(keep_saved)
    return {
        "viewport": f"{VIEWPORT['width']}x{VIEWPORT['height']}",
        "invite_to_consent_s": round(consent_s, 2),
        "invite_to_first_drawable_s": round(drawable_s, 2),
        "keep_to_saved_s": {"median": round(float(np.median(ks)), 2),
                            "max": round(float(ks.max()), 2), "n": len(ks)},
        "hurried_session": {
            "demos_kept": done, "rejected": rejected, "reached": session.state,
            "total_s": round(total, 1), "drawing_s": round(drawing, 1),
            "replay_watching_s": round(watching, 1),
            "replays_at_real_speed_would_take_s": round(replay_total, 1),
            "promise_s": PROMISE_S, "within_promise": total <= PROMISE_S,
        },
    }
