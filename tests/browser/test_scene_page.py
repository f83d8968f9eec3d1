"""The participant page itself in a real browser: viser's developer panel is absent, the invite
token leaves the address bar once connected (a session key resumes a reload), the sample
study's fresh participant gets from the printed link to the drawing screen, every camera preset
frames the whole floor at 1280x800 (pixels), an expired invite is refused, and the study's own
consent text and questionnaire choice are what the participant gets."""

from __future__ import annotations

from datetime import timedelta

import numpy as np

from server import sample
from server.db import session_scope
from server.models import Participant, Study
from server.models.core import utcnow
from server.scene.bench import DISMISS_WEBGL_NOTICE
from server.scene.scene_math import hex_rgb
from server.scene.stage import GOAL_COLOR
from server.services import accounts, membership, participants, studies, surveys
from server.services.participants import invite_url
from sim.robot import ROBOT_HEIGHT
from tests.browser.conftest import Env, open_scene, settle_camera, shot, wait_for, watch_camera
from tests.browser.test_scene_browser import seed_all_demos


def test_no_developer_panel_and_no_token_in_the_address_bar(env: Env, context) -> None:
    _, pid, url = env.participant()
    token = url.rsplit("/p/", 1)[1]
    page = context.new_page()
    open_scene(page, url, button="I agree")
    assert page.locator("style#navstudy-override-css").count() == 1
    # viser's "Configuration & diagnostics" button is in the page, and hidden.
    icon = page.locator(".tabler-icon-adjustments")
    assert icon.count() >= 1 and not icon.first.is_visible()
    # Its panel (websocket URL, scene tree, Save Canvas) stays collapsed for good.
    assert not any(x.is_visible() for x in page.get_by_text("Save Canvas").all())
    # Once connected and identified, the page holds a session key, not the invite token.
    wait_for(lambda: "websocket=" not in page.url, what="the link gone from the address bar")
    assert token not in page.url
    saved = page.evaluate("sessionStorage.getItem('navstudy-ws')")
    assert "/s/" in saved and token not in saved
    assert token not in page.inner_text("body")  # nowhere on the screen
    shot(page, "12_page_no_dev_panel")
    # A reload of the tab resumes the same participant through the key.
    first = env.session(pid, "consent")
    page.reload()
    page.get_by_role("button", name="I agree").wait_for(timeout=30_000)
    assert len([s for s in env.scene.session_of(pid) if s is not first]) >= 1
    assert "websocket=" not in page.url


def test_no_developer_panel_while_the_scene_has_no_controls(context, tmp_path) -> None:
    """viser shows its server controls (websocket URL, Save Canvas) by itself whenever the
    panel holds no controls: at connection, before a screen's arrive, and between screens.
    A page with no controls at all, as a participant's is for that moment, never shows them
    (the override once hid only the button that toggles them; this failed in CI's order)."""
    import socket

    from server.scene.client_page import viser_server

    with socket.socket() as sock:
        sock.bind(("127.0.0.1", 0))
        port = sock.getsockname()[1]
    server = viser_server(host="127.0.0.1", port=port, page_dir=tmp_path / "page")
    try:
        page = context.new_page()
        page.goto(f"http://127.0.0.1:{port}/")
        page.wait_for_selector("canvas", timeout=30_000)
        wait_for(lambda: len(server.get_clients()) == 1, what="the page to connect")
        save = page.get_by_text("Save Canvas")
        wait_for(lambda: save.count() >= 1, what="viser's server controls in the page")
        assert not any(x.is_visible() for x in save.all())
        page.close()
    finally:
        server.stop()


def test_the_sample_studys_fresh_participant_reaches_the_drawing_screen(env: Env, context,
                                                                        monkeypatch) -> None:
    # The personas' demonstrations are not under test here (and cost a minute to process).
    monkeypatch.setattr(sample, "persona_strokes", lambda *a, **k: [])
    fresh = sample.seed_sample(env.settings)["fresh"]
    page = context.new_page()
    open_scene(page, fresh["invite_url"], button="I agree")  # not yet consented
    page.get_by_role("button", name="I agree").click()
    page.get_by_role("button", name="Start").click()
    s = env.session(fresh["id"], "drawing")
    page.get_by_role("button", name="Watch replay").wait_for(timeout=15_000)
    assert s.stage is not None and s.drawing.enabled
    shot(page, "13_fresh_sample_participant")


# -- framing at 1280x800: the whole floor, robot, person and goal left of the panel ------------
WIDE = {"width": 1280, "height": 800}



def _pixel(session, xyz) -> tuple[float, float]:
    """Where the browser draws a world point, from the camera it reports (1280x800)."""
    import viser.transforms as tf

    cam = session.client.camera
    pc = tf.SO3(np.asarray(cam.wxyz)).as_matrix().T @ (np.asarray(xyz) - cam.position)
    f = (WIDE["height"] / 2) / np.tan(cam.fov / 2)
    return WIDE["width"] / 2 + f * pc[0] / pc[2], WIDE["height"] / 2 + f * pc[1] / pc[2]


def _patch(img: np.ndarray, xy: tuple[float, float], r: int) -> np.ndarray:
    x, y = int(round(xy[0])), int(round(xy[1]))
    return img[max(0, y - r):y + r + 1, max(0, x - r):x + r + 1].reshape(-1, 3).astype(int)


def _floor_like(patch: np.ndarray) -> bool:
    """Some pixel is the floor's light grey: lit 217-226, about 200 through the overview's
    see-through wall; a solid wall renders 190 or darker, the page's background white."""
    lo, hi = patch.min(axis=1), patch.max(axis=1)
    return bool(((lo >= 193) & (hi <= 240) & (hi - lo <= 12)).any())


def _near(patch: np.ndarray, rgb, cos: float | None) -> bool:
    """Some pixel has the colour ``rgb`` as lit: the same hue (cosine of the colour vectors
    at least ``cos``, lighting scales a face's colour), or for a dark grey (``cos`` None)
    within 60 of it."""
    rgb = np.asarray(rgb, float)
    if cos is None:
        return bool((np.linalg.norm(patch - rgb, axis=1) < 60).any())
    norm = np.linalg.norm(patch, axis=1) * np.linalg.norm(rgb)
    with np.errstate(invalid="ignore", divide="ignore"):
        sim = (patch @ rgb) / norm
    return bool(((sim >= cos) & (patch.max(axis=1) >= 60)).any())


def test_every_preset_frames_the_whole_floor_robot_person_and_goal(env: Env, browser) -> None:
    from PIL import Image

    with session_scope(env.settings.db_url) as db:  # ranks 0 and 4: corridor, room first
        study = studies.create_study(db, name="framing", scene_order="counterbalanced",
                                     actor="test")
        made = [participants.create_participant(db, study_id=study.id, actor="test")
                for _ in range(5)]
        for p, _ in made:
            participants.record_consent(db, participant=p)
        runs = [(made[i][0].id, invite_url(env.settings, made[i][1])) for i in (0, 4)]
    ctx = browser.new_context(viewport=WIDE)
    try:
        for pid, url in runs:
            page = ctx.new_page()
            open_scene(page, url, button="Start")
            page.get_by_role("button", name="Start").click()
            s = env.session(pid, "drawing")
            # the test browser's "Software WebGL rendering detected" notice (a participant's
            # browser with a GPU has none) covers the top-left: close it
            assert page.evaluate(DISMISS_WEBGL_NOTICE)
            page.get_by_text("Software WebGL rendering detected").wait_for(state="hidden")
            layout, sc = s.stage.layout, s.stage.scenario
            x0, y0, x1, y1 = layout.bounds
            # top-down first: the session starts in the overview, and a camera that does not
            # move reports nothing to wait on
            for view, button in (("top", "Top-down"), ("overview", "Overview")):
                watch_camera(s)
                page.get_by_role("button", name=button).click()
                wait_for(lambda view=view, s=s: s.view == view, what=f"the {view} view")
                settle_camera(s, timeout=60)
                # the panel's mark of the view arrives after the camera; then two painted
                # frames, so the screenshot shows the scene at the new camera
                page.get_by_text(f"View: {button}").first.wait_for(timeout=15_000)
                page.evaluate("new Promise(r => requestAnimationFrame(() => "
                              "requestAnimationFrame(r)))")
                path = shot(page, f"14_framing_{layout.name}_{view}")
                img = np.asarray(Image.open(path).convert("RGB"))
                # the panel's left edge: where its buttons begin
                edge = page.get_by_role("button", name="Watch replay").bounding_box()["x"]
                assert edge >= WIDE["width"] - 420
                inset = 0.12
                for cx, cy in ((x0, y0), (x0, y1), (x1, y0), (x1, y1)):
                    xy = _pixel(s, (cx + inset * np.sign(x1 + x0 - 2 * cx),
                                    cy + inset * np.sign(y1 + y0 - 2 * cy), 0.0))
                    assert 0 <= xy[0] < edge and 0 <= xy[1] < WIDE["height"], (view, cx, cy, xy)
                    assert _floor_like(_patch(img, xy, 2)), \
                        f"{layout.name} {view}: floor corner ({cx}, {cy}) not seen at {xy}"
                hx, hy, hyaw = sc.human  # a shoulder: the torso's colour from either view
                shoulder = (hx - 0.18 * np.sin(hyaw), hy + 0.18 * np.cos(hyaw), 1.36)
                things = {"robot": ((*sc.robot_start[:2], ROBOT_HEIGHT), (60, 60, 70), None),
                          "goal": ((*sc.goal, 0.15), GOAL_COLOR, 0.97),
                          "person": (shoulder, hex_rgb(sc.color), 0.95)}
                for what, (xyz, rgb, cos) in things.items():
                    xy = _pixel(s, xyz)
                    assert 0 <= xy[0] < edge and 0 <= xy[1] < WIDE["height"], (what, view, xy)
                    assert _near(_patch(img, xy, 4), rgb, cos), \
                        f"{layout.name} {view}: the {what} is not drawn at {xy}"
            page.close()
    finally:
        ctx.close()


def test_an_expired_invite_and_its_session_key_show_the_invalid_link_screen(
        env: Env, context) -> None:
    study_id, pid, url = env.participant()
    key = env.scene.keys.issue(pid)  # as if the tab had been identified before
    with session_scope(env.settings.db_url) as db:  # the study's invites live 1 day
        accounts.set_invite_lifetime(db, study=db.get(Study, study_id), days=1.0, actor="test")
        db.get(Participant, pid).created_at = utcnow() - timedelta(days=1, minutes=1)
        db.commit()
    page = context.new_page()
    open_scene(page, url, text="This link is no longer valid")
    shot(page, "16_expired_invite")
    assert page.get_by_role("button", name="I agree").count() == 0
    base = env.settings.scene_url
    page.goto(f"{base}/?websocket={base.replace('http', 'ws')}/s/{key}")
    page.get_by_text("This link is no longer valid").first.wait_for(timeout=30_000)
    assert page.get_by_role("button", name="I agree").count() == 0
    with session_scope(env.settings.db_url) as db:
        assert db.get(Participant, pid).consent_at is None  # nothing was recorded


def test_the_studys_consent_text_and_questionnaire_choice(env: Env, context) -> None:
    with session_scope(env.settings.db_url) as db:
        exp = accounts.create_experimenter(db, username="scene-owner", password="a long one!")
        study = membership.create_study(db, experimenter=exp, name="own consent")
        p, token = participants.create_participant(db, study_id=study.id, actor="test")
        membership.set_options(db, by=exp, study_id=study.id, condition_order="fixed",
                               layouts=["corridor", "room"], questionnaires=["evaluation"],
                               consent_text="**Pilot consent.** You draw robot paths for "
                               "about 25 minutes; the lab keeps them for five years.")
        pid, url = p.id, invite_url(env.settings, token)
    seed_all_demos(env, pid)  # every demo done: next comes the closing questionnaire, if asked
    page = context.new_page()
    open_scene(page, url, button="I agree")
    page.get_by_text("the lab keeps them for five years").first.wait_for(timeout=15_000)
    assert page.get_by_text("How should a robot move around people?").count() == 0
    shot(page, "17_study_consent")
    page.get_by_role("button", name="I agree").click()
    # the study did not choose the demo_interface questionnaire: straight to the thank-you
    page.get_by_text("Your demonstrations are saved").first.wait_for(
        timeout=30_000)
    s = env.session(pid, "done")
    assert page.get_by_role("button", name="Submit answers").count() == 0
    with session_scope(env.settings.db_url) as db:
        assert surveys.answers_of_study(db, study.id) == []
        assert db.get(Participant, pid).consent_at is not None
    assert s.session_id is None  # the sitting was ended
