"""The participant scene's controls in a real browser: the continuous speed keys (issue 12),
skip and Keep after it, a withdrawal while connected, a counterbalanced study's pair order and
the speed reset of every attempt (issue 18 item 9)."""

from __future__ import annotations

import numpy as np

from demos.stroke import Stroke
from server.db import session_scope
from server.scene.order import pair_order, recorded_order
from server.scene.scene_math import DEFAULT_SPEED, SPEED_DOWN_KEY, SPEED_UP_KEY
from server.services import participants, studies
from server.services.participants import invite_url
from sim.layout import get_layout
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


def test_counterbalanced_order_is_shown_and_recorded_and_redo_resets_the_speed(
        env: Env, context) -> None:
    with session_scope(env.settings.db_url) as db:  # the study's second participant: rank 1
        study = studies.create_study(db, name="counterbalanced scene", actor="test",
                                     scene_order="counterbalanced")
        made = [participants.create_participant(db, study_id=study.id, actor="test")
                for _ in range(2)]
        p, token = made[1]
        participants.record_consent(db, participant=p)
        pid, url = p.id, invite_url(env.settings, token)
    order = pair_order("counterbalanced", 1)
    assert order[0] != pair_order("fixed", 0)[0]  # not the layout file's first pair
    page = context.new_page()
    s = start_drawing(env, page, pid, url)
    layout, scenario = order[0]
    person = get_layout(layout).scenario(scenario).label
    assert s.pair == order[0]
    label(page, f"{layout}, pair 1 of 4, demo 1 of 3")  # its first place in this order
    label(page, f"person: {person}")
    shot(page, "15_counterbalanced_first_pair")
    with session_scope(env.settings.db_url) as db:
        row = recorded_order(db, pid)
        assert [tuple(x) for x in row.steps] == list(order)
        assert (row.design, row.rank) == ("counterbalanced", 1)
    # Speed 0.25 for a stroke that is rejected (it stops far from the cone); after Redo the
    # next attempt starts at the study's default speed again: slider, text and drawing.
    _press(page, s, "4")
    label(page, "0.25 m/s")
    start = get_layout(layout).scenario(scenario).robot_start
    drag(page, s, [start[:2], (start[0] + 0.6 * np.cos(start[2]),
                               start[1] + 0.6 * np.sin(start[2]))])
    page.get_by_role("button", name="Watch replay").click()
    wait_for(lambda: s.state == "rejected", what="the rejection")
    assert "end_far_from_goal" in s.rejection.codes
    page.get_by_role("button", name="Redo").click()
    wait_for(lambda: s.state == "drawing" and s.drawing.speed == DEFAULT_SPEED
             and s.panel.speed.value == DEFAULT_SPEED, what="the default speed after Redo")
    label(page, f"{DEFAULT_SPEED:.2f} m/s")
    assert f"{DEFAULT_SPEED:.2f} m/s" in s.panel.speed_now.content
