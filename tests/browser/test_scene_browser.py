"""The demonstration session in a real browser: consent, drawing with hotkeys, replay, Keep,
Redo, rejection, isolation of two participants, the questionnaire, and invalid links.

Screenshots of the main screens go to ``tests/browser/artifacts/`` (git-ignored).
"""

from __future__ import annotations

import functools

import numpy as np
import pytest
import viser

from demos.stroke import Stroke
from server.db import session_scope
from server.scene.bench import hurried_strokes
from server.scene.screens import likert_labels
from server.services import demos, participants, surveys
from study.questionnaires import DEMO_INTERFACE
from tests.browser.conftest import (
    VIEWPORT,
    Env,
    drag,
    open_scene,
    settle_camera,
    shot,
    wait_for,
    watch_camera,
)

# Through the corridor, from the robot (0.6, 1.1) past the human (4.0, 0.4) to the cone.
# Keep processes the stroke again, in the server's stroke-process pool: its first use starts
# the pool's processes, which on a loaded 2-core machine takes tens of seconds.
KEEP_MS = 90_000
GOOD = [(0.6, 1.1), (2.0, 1.4), (4.0, 1.6), (6.0, 1.4), (7.3, 1.1)]


def kept(env: Env, participant_id: int) -> list:
    with session_scope(env.settings.db_url) as db:
        return demos.list_demos(db, participant_id=participant_id)


def typed(env: Env, text: str) -> bool:
    """Whether some client's text input holds ``text`` on the server's side."""
    return any(isinstance(h, viser.GuiTextHandle) and h.value == text
               for sess in list(env.scene.sessions.values())
               for h in list(sess.client.gui._gui_input_handle_from_uuid.values()))


def replaying(s) -> None:
    """Wait until the stroke is processed; it must not be rejected (the reasons if it is)."""
    wait_for(lambda: s.state in ("replay", "review", "rejected"), 30, what="the processing")
    assert s.state != "rejected", (s.rejection.codes, s.panel.status.content)


def tap(page, name: str) -> None:
    """Click a button that the replay's frames keep re-rendering (a plain click waits for a
    stable element, which it never gets while the robot moves)."""
    button = page.get_by_role("button", name=name, exact=True)
    button.wait_for(state="visible", timeout=15_000)
    button.dispatch_event("click")


def label(page, text: str, timeout: float = 15_000) -> None:
    page.get_by_text(text).first.wait_for(timeout=timeout)


def top_down(page, s) -> None:
    """Switch to the top-down view and wait until the browser's camera is there."""
    watch_camera(s)
    page.get_by_role("button", name="Top-down").click()
    wait_for(lambda: s.view == "top", what="the top-down view")
    settle_camera(s)


def start_drawing(env: Env, page, pid: int, url: str):
    """Open the invite link of a consented participant and get to the drawing screen."""
    open_scene(page, url, button="Start")
    page.get_by_role("button", name="Start").click()
    s = env.session(pid, "drawing")
    top_down(page, s)
    return s


def test_draw_with_hotkeys_replay_redo_keep_and_resume(env: Env, context) -> None:
    _, pid, url = env.participant()
    page = context.new_page()
    open_scene(page, url, button="I agree")
    shot(page, "01_consent")
    page.get_by_role("button", name="I agree").click()
    page.get_by_role("button", name="Start").wait_for(timeout=15_000)
    with session_scope(env.settings.db_url) as db:
        assert participants.get_participant(db, pid).consent_at is not None
    page.get_by_role("button", name="Start").click()
    s = env.session(pid, "drawing")
    top_down(page, s)
    label(page, "corridor, pair 1 of 4, demo 1 of 3")

    # First try: replay, skipped to the end, then Redo -> nothing stored.
    drag(page, s, GOOD)
    page.get_by_role("button", name="Watch replay").click()
    replaying(s)
    tap(page, "Skip to the end")
    wait_for(lambda: s.state == "review", timeout=30, what="the end of the replay")
    page.get_by_role("button", name="Redo").click()
    wait_for(lambda: s.state == "drawing", what="drawing again")
    assert kept(env, pid) == [] and len(s.drawing.points()) == 0
    # The drawing controls appear only after the floor's drag binding (messages in order).
    page.get_by_role("button", name="Watch replay").wait_for(state="visible", timeout=15_000)

    # Second try: key 1 (0.10 m/s) at the start, key 4 (0.25 m/s) after the first waypoint;
    # the replay watched to its end (4x fast-forward after the robot is under way); Keep.
    drag(page, s, GOOD, keys={0: "1", 1: "4"})
    assert len(s.drawing.points()) >= 5
    shot(page, "02_drawing")
    page.get_by_role("button", name="Watch replay").click()
    wait_for(lambda: s.state == "replay", what="the replay")
    wait_for(lambda: s.stage.robot.position[0] > GOOD[0][0] + 0.2, what="the robot under way")
    tap(page, "4×")
    wait_for(lambda: s.player is not None and s.player.speedup == 4, what="4x fast-forward")
    shot(page, "03_replay")
    wait_for(lambda: s.state == "review", timeout=60, what="the end of the replay")
    assert kept(env, pid) == []  # nothing is stored before Keep
    page.get_by_role("button", name="Keep").click()
    label(page, "corridor, pair 1 of 4, demo 2 of 3", timeout=KEEP_MS)
    rows = kept(env, pid)
    assert len(rows) == 1 and rows[0].kept
    assert (rows[0].layout, rows[0].scenario, rows[0].view) == ("corridor", 0, "top")
    assert rows[0].stroke["replay"] == "fast"  # watched to the end, partly fast-forwarded
    assert rows[0].session_id == s.session_id
    speeds = np.array(Stroke.model_validate(rows[0].stroke).points)[:, 2]
    assert speeds[0] == pytest.approx(0.10) and speeds[-1] == pytest.approx(0.25)
    assert np.isclose(speeds, 0.10).sum() >= 2 and np.isclose(speeds, 0.25).sum() >= 2
    assert set(np.round(speeds, 2)) <= {0.10, 0.25}

    # A reload is a new client id: progress comes from the database.
    page.reload()
    page.get_by_role("button", name="Start").first.wait_for(timeout=30_000)
    page.get_by_role("button", name="Start").click()
    label(page, "corridor, pair 1 of 4, demo 2 of 3", timeout=KEEP_MS)


def test_stroke_into_the_human_is_rejected_with_its_reason(env: Env, context) -> None:
    _, pid, url = env.participant(consent=True)
    page = context.new_page()
    s = start_drawing(env, page, pid, url)
    drag(page, s, [(0.6, 1.1), (2.4, 0.8), (4.0, 0.45)], step=0.45)
    page.get_by_role("button", name="Watch replay").click()
    wait_for(lambda: s.state == "rejected", what="the rejection")
    label(page, "This path cannot be used.")
    # Every problem at once: into the person, and not ending at the green cone.
    assert s.rejection.codes == ["end_far_from_goal", "collision"]
    spots = [n for n in s.client.scene._handle_from_node_name if n.startswith("/problems/")
             and not n.endswith("label")]
    assert len(spots) == 2  # each problem's spot is marked in the scene
    label(page, "Path rejected")  # the notification
    # While rejected, only Redo: nothing else to press.
    assert page.get_by_role("button", name="Keep").count() == 0 or not \
        page.get_by_role("button", name="Keep").is_visible()
    shot(page, "04_rejection")
    assert kept(env, pid) == []
    assert not s.drawing.enabled  # no drawing until Redo
    page.get_by_role("button", name="Human's eye view").click()
    wait_for(lambda: s.view == "human", what="the human's eye view")
    settle_camera(s)
    shot(page, "08_human_view")
    page.get_by_role("button", name="Redo").click()
    wait_for(lambda: s.state == "drawing" and s.drawing.enabled, what="drawing after Redo")
    assert kept(env, pid) == []


def test_two_participants_do_not_see_each_other(env: Env, browser) -> None:
    _, pid_a, url_a = env.participant(consent=True)
    _, pid_b, url_b = env.participant(consent=True)
    ctx_a, ctx_b = browser.new_context(viewport=VIEWPORT), browser.new_context(viewport=VIEWPORT)
    try:
        page_a, page_b = ctx_a.new_page(), ctx_b.new_page()
        a = start_drawing(env, page_a, pid_a, url_a)
        b = start_drawing(env, page_b, pid_b, url_b)
        drag(page_a, a, GOOD)
        assert len(a.drawing.points()) >= 5 and len(b.drawing.points()) == 0
        # A's path is a node of A's client scene only.
        assert "/drawing/path" in a.client.scene._handle_from_node_name
        assert "/drawing/path" not in b.client.scene._handle_from_node_name
        page_a.get_by_role("button", name="Watch replay").click()
        replaying(a)
        tap(page_a, "Skip to the end")
        wait_for(lambda: a.state == "review", timeout=30, what="A's replay")
        assert b.state == "drawing" and b.stage.robot.position[0] == pytest.approx(0.6)
        page_a.get_by_role("button", name="Keep").click()
        label(page_a, "corridor, pair 1 of 4, demo 2 of 3", timeout=KEEP_MS)
        label(page_b, "corridor, pair 1 of 4, demo 1 of 3")
        assert not page_b.get_by_text("demo 2 of 3").count()
        assert len(kept(env, pid_a)) == 1 and kept(env, pid_b) == []
    finally:
        ctx_a.close()
        ctx_b.close()


@functools.cache
def all_pairs_strokes() -> dict[tuple[str, int], list[Stroke]]:
    """Three accepted strokes for every pair (swerves around the person, found by processing:
    they follow any change of a layout's pairs)."""
    return {pair: [Stroke(layout=pair[0], scenario=pair[1], points=pts.tolist(), view="top")
                   for pts in found] for pair, found in hurried_strokes().items()}


def seed_all_demos(env: Env, pid: int) -> None:
    """Every pair's three kept demos, as if drawn already."""
    with session_scope(env.settings.db_url) as db:
        p = participants.get_participant(db, pid)
        for strokes in all_pairs_strokes().values():
            for st in strokes[:3]:
                demos.submit_demo(db, participant=p, stroke=st)


def test_questionnaire_answers_reach_the_survey_export(env: Env, context) -> None:
    study_id, pid, url = env.participant()
    seed_all_demos(env, pid)  # all 8 pairs x 3 kept demos already
    page = context.new_page()
    open_scene(page, url, button="I agree")
    page.get_by_role("button", name="I agree").click()
    label(page, "Drawing the robot's path and speed was intuitive.")
    s = env.session(pid, "questionnaire")
    page.get_by_role("button", name="Submit answers").wait_for(timeout=15_000)
    shot(page, "05_questionnaire")
    submit = page.get_by_role("button", name="Submit answers")
    # every button says what it means, from "1 strongly disagree" to "5 strongly agree"
    names = likert_labels(DEMO_INTERFACE.items[0].anchors)
    assert names[0] == "1 strongly disagree" and names[-1] == "5 strongly agree"
    for name in names:
        assert page.get_by_role("button", name=name, exact=True).count() == 3  # one per item
    for i, score in enumerate((4, 5, 2)):  # one button group per item, in order
        page.get_by_role("button", name=names[score - 1], exact=True).nth(i).click()
        label(page, f"Your answer: {score}")
    wait_for(submit.is_enabled, what="the submit button")
    submit.click()
    label(page, "Your demonstrations and answers are saved")
    shot(page, "06_thank_you")
    with session_scope(env.settings.db_url) as db:
        code = participants.get_participant(db, pid).code
        rows = [r for r in surveys.answers_of_study(db, study_id) if r["participant"] == code]
    assert {r["item"]: r["score"] for r in rows} == {
        "comfortable_interaction": 4, "intuitive_drawing": 5, "liked_environments": 2}
    assert {r["questionnaire"] for r in rows} == {"demo_interface"}
    assert s.state == "done" and rows[0]["session_id"] is not None
    # A reload after the end shows only a message: until the experimenter opens the
    # evaluation session, that its next appointment is pending (the evaluation's routing).
    page.reload()
    label(page, "Your next appointment is pending", timeout=30_000)
    assert page.get_by_role("button", name="Submit answers").count() == 0


def test_unknown_token_sees_only_a_message_and_code_fallback_works(env: Env, context) -> None:
    page = context.new_page()
    base = env.settings.scene_url
    open_scene(page, f"{base}/?websocket={base.replace('http', 'ws')}/p/not-a-real-token-x",
               text="This link is no longer valid")
    shot(page, "07_invalid_link")
    assert page.get_by_role("button", name="I agree").count() == 0
    assert page.get_by_role("button", name="Watch replay").count() == 0
    (invalid,) = [x for x in env.scene.sessions.values() if x.state == "invalid"]
    assert invalid.stage is None and invalid.panel is None
    assert not [n for n in invalid.client.scene._handle_from_node_name if n.startswith("/world")]

    # Without a token in the link: the session code modal, then the participant's consent.
    _, pid, url = env.participant()
    token = url.rsplit("/p/", 1)[1]
    page2 = context.new_page()
    open_scene(page2, base, button="Continue")
    page2.get_by_role("dialog").get_by_role("textbox").fill(token)
    # viser sends a text input's value to the server a moment after typing: wait for it there
    wait_for(lambda: typed(env, token), what="the typed session code at the server")
    page2.get_by_role("button", name="Continue").click()
    page2.get_by_role("button", name="I agree").wait_for(timeout=15_000)
    assert env.session(pid, "consent").participant_id == pid

