"""The participant scene's controls in a real browser: the continuous speed keys (issue 12),
skip and Keep after it, and a withdrawal while connected."""

from __future__ import annotations

import numpy as np

from demos.stroke import Stroke
from server.db import session_scope
from server.scene.scene_math import SPEED_DOWN_KEY, SPEED_UP_KEY
from server.services import participants
from tests.browser.conftest import Env, _press, drag, shot, wait_for
from tests.browser.test_scene_browser import GOOD, KEEP_MS, kept, label, start_drawing, tap


def test_speed_keys_ramp_the_speed_and_skip_then_keep(env: Env, context) -> None:
    _, pid, url = env.participant(consent=True)
    page = context.new_page()
    s = start_drawing(env, page, pid, url)
    for _ in range(5):  # 0.15 -> 0.10 m/s, no preset key pressed
        _press(page, s, SPEED_DOWN_KEY)
    label(page, "0.10 m/s")  # the current speed, shown while drawing
    drag(page, s, GOOD, every_move=SPEED_UP_KEY)
    label(page, "0.25 m/s")
    shot(page, "10_speed_ramp")
    page.get_by_role("button", name="Watch replay").click()
    tap(page, "Skip to the end")
    page.get_by_role("button", name="Keep").wait_for(timeout=30_000)  # Keep follows a skip
    page.get_by_role("button", name="Keep").click()
    label(page, "corridor, pair 1 of 4, demo 2 of 3", timeout=KEEP_MS)
    (row,) = kept(env, pid)
    assert row.stroke["replay"] == "skipped"
    speeds = np.array(Stroke.model_validate(row.stroke).points)[:, 2]
    assert len(set(np.round(speeds, 2))) >= 10  # raw stored speeds rise through >= 10 values
    assert np.all(np.diff(speeds) >= -1e-9) and speeds[-1] > speeds[0]
    # The next demo starts again at the default speed, not at the last stroke's.
    wait_for(lambda: s.state == "drawing" and s.drawing.speed == 0.15, what="default speed")


def test_withdrawn_while_connected_sees_the_invalid_link_screen(env: Env, context) -> None:
    _, pid, url = env.participant(consent=True)
    page = context.new_page()
    s = start_drawing(env, page, pid, url)
    drag(page, s, GOOD[:3])
    with session_scope(env.settings.db_url) as db:
        participants.withdraw(db, participant_id=pid, settings=env.settings, actor="test")
    label(page, "This link is no longer valid", timeout=20_000)
    shot(page, "11_withdrawn")
    assert s.state == "invalid" and s.stage is None
    assert page.get_by_role("button", name="Watch replay").count() == 0
    text = page.inner_text("body")
    assert f"participant {pid}" not in text and "not found" not in text
