"""The participant page itself in a real browser: viser's developer panel is absent, the invite
token leaves the address bar once connected (a session key resumes a reload), and the sample
study's fresh participant gets from the printed link to the drawing screen."""

from __future__ import annotations

from server import sample
from tests.browser.conftest import Env, open_scene, shot, wait_for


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
