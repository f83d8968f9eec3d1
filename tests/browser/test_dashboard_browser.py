"""The experimenter dashboard in a real Chromium, against a real ``navstudy serve`` process with
a real ``navstudy worker`` (huey consumer) on SQLite. Screenshots go to tests/browser/artifacts
(git-ignored), at 1280×800. Every wait is on something the page shows, never a fixed sleep.
"""

from __future__ import annotations

import csv
import io
import json
import re
import threading
import zipfile
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

import httpx
import pandas as pd
import pytest

from study.simulate import simulate_study
from tests.browser.conftest import shot, wait_for
from tests.server._procs import TINY, free_port, room_strokes, start_worker

PASSWORD = "dashboard password 1"
VIEW = {"width": 1280, "height": 800}
N_SIMULATED = 12


@dataclass
class Stack:
    base: str
    api: httpx.Client
    exp: dict[str, str]

    def participant(self, study_id: int, code: str | None = None) -> dict:
        r = self.api.post(f"/studies/{study_id}/participants",
                          json={} if code is None else {"code": code}, headers=self.exp)
        assert r.status_code == 201, r.text
        return r.json()

    def demos(self, p: dict) -> None:
        for s in room_strokes():
            r = self.api.post(f"/participants/{p['id']}/demonstrations",
                              json=s.model_dump(mode="json"),
                              headers={"Authorization": f"Bearer {p['invite_token']}"})
            assert r.status_code == 201, r.text


@pytest.fixture(scope="module")
def stack(tmp_path_factory) -> Iterator[Stack]:
    """The app served by uvicorn in this process (its imports are done already: a fresh
    ``navstudy serve`` can take a minute to import on a loaded 2-core machine) and a real
    ``navstudy worker`` process on the same SQLite database and queue."""
    import uvicorn

    from server.app import create_app
    from server.db import session_scope
    from server.services.accounts import create_experimenter
    from server.settings import Settings

    data_dir = tmp_path_factory.mktemp("dashboard")
    settings = Settings(data_dir=data_dir, database_url=None, redis_url=None)
    app = create_app(settings)
    with session_scope(settings.db_url) as db:
        create_experimenter(db, username="alice", password=PASSWORD)
    worker = start_worker(data_dir)  # starts importing now; jobs wait in the queue for it
    port = free_port()
    server = uvicorn.Server(uvicorn.Config(app, host="127.0.0.1", port=port,
                                           log_level="warning"))
    thread = threading.Thread(target=server.run, daemon=True)
    thread.start()
    wait_for(lambda: server.started, what="the dashboard server")
    base = f"http://127.0.0.1:{port}"
    try:
        with httpx.Client(base_url=f"{base}/api/v1", timeout=60) as api:
            r = api.post("/auth/login", json={"username": "alice", "password": PASSWORD})
            assert r.status_code == 200, r.text
            yield Stack(base, api, {"Authorization": f"Bearer {r.json()['token']}"})
    finally:
        worker.stop()
        server.should_exit = True
        thread.join(timeout=30)


@pytest.fixture
def page(browser, stack):
    ctx = browser.new_context(viewport=VIEW, base_url=stack.base, accept_downloads=True)
    ctx.grant_permissions(["clipboard-read", "clipboard-write"], origin=stack.base)
    pg = ctx.new_page()
    pg.set_default_timeout(120_000)  # a withdrawal or figure on a loaded 2-core machine
    yield pg
    ctx.close()


def sign_in(page, password: str = PASSWORD) -> None:
    page.goto("/")
    page.get_by_label("Username").fill("alice")
    page.get_by_label("Password").fill(password)
    page.get_by_label("Password").press("Enter")  # the keyboard alone signs in


def test_sign_in_with_a_wrong_password_then_the_right_one(page) -> None:
    sign_in(page, "not the password")
    alert = page.get_by_role("alert")
    alert.wait_for()
    assert "Wrong username or password" in alert.inner_text()
    shot(page, "dashboard_01_wrong_password")
    sign_in(page)
    page.get_by_role("heading", name="Studies").wait_for()
    cookie = next(c for c in page.context.cookies() if c["name"] == "navstudy_session")
    assert cookie["httpOnly"] and cookie["sameSite"] == "Strict"
    shot(page, "dashboard_02_signed_in")
    page.get_by_role("button", name="Sign out").click()
    page.get_by_role("heading", name="Experimenter sign-in").wait_for()
    page.goto("/")  # the session is revoked: back to the sign-in page
    page.get_by_role("heading", name="Experimenter sign-in").wait_for()


def test_create_a_study_with_the_apis_messages(page, stack) -> None:
    sign_in(page)
    page.get_by_label("Name", exact=True).fill("Corridor pilot")
    page.get_by_label("Demos per scenario (3–5)").fill("7")
    page.get_by_role("button", name="Create study").click()
    msg = page.locator("#err-demos_per_scenario")
    msg.wait_for()
    assert "less than or equal to 5" in msg.inner_text()
    shot(page, "dashboard_03_create_study_error")
    page.get_by_label("Demos per scenario (3–5)").fill("4")
    page.get_by_label("Description").fill("Pilot with the corridor only, fixed order.")
    page.get_by_label("room").uncheck()
    page.get_by_label("Training preset").select_option("fast")
    page.get_by_label("Condition order").select_option("fixed")
    page.get_by_label("Consent text").fill("I agree to take part in this pilot.")
    page.get_by_role("button", name="Create study").click()
    page.get_by_role("heading", name="Corridor pilot").wait_for()
    assert "condition order fixed" in page.inner_text("main")
    shot(page, "dashboard_04_study_created")
    study = next(s for s in stack.api.get("/studies", headers=stack.exp).json()
                 if s["name"] == "Corridor pilot")
    assert study["demos_per_scenario"] == 4 and study["training_preset"] == "fast"


def test_bulk_add_participants_and_copy_an_invite_link(page, stack) -> None:
    r = stack.api.post("/studies", json={"name": "Bulk study"}, headers=stack.exp)
    sid = r.json()["id"]
    sign_in(page)
    page.goto(f"/studies/{sid}")
    page.get_by_label("How many").fill("3")
    page.get_by_role("button", name="Add participants").click()
    page.get_by_role("button", name="Copy link").first.wait_for()
    assert page.get_by_role("button", name="Copy link").count() == 3
    link = page.get_by_label("invite link of P02").input_value()
    page.get_by_role("button", name="Copy link").nth(1).click()
    page.get_by_role("button", name="Copied").wait_for()
    assert page.evaluate("navigator.clipboard.readText()") == link
    page.locator("summary", has_text="QR code").nth(1).focus()
    page.keyboard.press("Enter")  # the QR code opens from the keyboard too
    page.locator("details").nth(1).locator("svg").wait_for()
    # the grid polls: the new rows appear without a reload
    page.locator("#row-P03").wait_for()
    shot(page, "dashboard_05_bulk_add_invites")
    token = link.rsplit("/p/", 1)[1]
    listed = stack.api.get(f"/studies/{sid}/participants", headers=stack.exp).json()
    p02 = next(p for p in listed if p["code"] == "P02")
    assert stack.api.get(f"/participants/{p02['id']}", headers={
        "Authorization": f"Bearer {token}"}).status_code == 200  # the copied link works


@pytest.fixture(scope="module")
def trained(stack) -> dict:
    """A participant with the room's kept demos (the persona's strokes)."""
    r = stack.api.post("/studies", json={"name": "Training study", "training_preset": "fast"},
                       headers=stack.exp)
    p = stack.participant(r.json()["id"])
    stack.demos(p)
    return p


def test_training_progress_advances_without_a_reload_then_cancel(page, stack, trained) -> None:
    slow = {**TINY, "epochs": 60, "steps_per_epoch": 400}
    r = stack.api.post(f"/participants/{trained['id']}/training-jobs",
                       json={"layout": "room", "overrides": slow}, headers=stack.exp)
    assert r.status_code == 202, r.text
    job = r.json()["id"]
    sign_in(page)
    page.goto(f"/participants/{trained['id']}")
    page.evaluate("window.__same_document = true")  # gone if the page reloads
    bar = page.get_by_label(f"training job {job} progress")
    bar.wait_for(timeout=120_000)
    first = int(bar.get_attribute("value"))
    page.wait_for_function(
        f"""() => {{ const b = document.querySelector('[aria-label="training job {job} progress"]');
                   return b && Number(b.value) >= {first + 2}; }}""", timeout=120_000)
    assert page.evaluate("window.__same_document") is True
    assert "ETA" in page.locator(f"#job-{job}").inner_text()
    page.locator("#train-h").scroll_into_view_if_needed()
    shot(page, "dashboard_06_training_progress")
    page.get_by_role("button", name=f"Cancel job {job}").click()
    page.locator(f"#job-{job}", has_text="cancelled").wait_for(timeout=120_000)
    assert page.evaluate("window.__same_document") is True
    page.locator("#train-h").scroll_into_view_if_needed()
    shot(page, "dashboard_07_training_cancelled")
    assert stack.api.get(f"/training-jobs/{job}", headers=stack.exp).json()["status"] == \
        "cancelled"


def test_participant_page_shows_the_demo_plots(page, trained) -> None:
    sign_in(page)
    page.goto(f"/participants/{trained['id']}")
    imgs = page.locator("figure.demo img")
    assert imgs.count() == len(room_strokes())
    page.wait_for_function("""() => [...document.querySelectorAll('figure.demo img')]
        .slice(0, 4).every(i => i.complete && i.naturalWidth > 100)""", timeout=60_000)
    page.locator("#demo-h").scroll_into_view_if_needed()
    shot(page, "dashboard_08_participant_demo_plots")


def test_withdraw_needs_the_code_and_says_what_was_deleted(page, stack, trained) -> None:
    sign_in(page)
    page.goto(f"/participants/{trained['id']}")
    page.get_by_label(re.compile("Type the participant's code")).fill("P99")
    page.get_by_role("button", name=re.compile("^Withdraw")).click()
    assert "nothing was deleted" in page.get_by_role("alert").inner_text()
    page.go_back()
    page.get_by_label(re.compile("Type the participant's code")).fill(trained["code"])
    page.get_by_role("button", name=re.compile("^Withdraw")).click()
    statement = page.locator("#withdrawn")
    statement.wait_for()
    text = statement.inner_text()
    assert f"{len(room_strokes())} demonstration rows" in text  # every stroke, the file's too
    assert "invite token" in text and "withdrawal record" in text
    shot(page, "dashboard_09_withdrawn")
    r = stack.api.get(f"/participants/{trained['id']}", headers=stack.exp)
    assert r.status_code == 404


@pytest.fixture(scope="module")
def simulated(stack) -> int:
    """A study whose participants answered as the simulated study's first N did; S01 also
    gave the room's demonstrations (so the Minari export has episodes)."""
    sid = stack.api.post("/studies", json={"name": "Simulated study"},
                         headers=stack.exp).json()["id"]
    records = pd.DataFrame(simulate_study(N_SIMULATED, seed=3))
    for code, rows in records.groupby("participant", sort=False):
        p = stack.participant(sid, code)
        auth = {"Authorization": f"Bearer {p['invite_token']}"}
        for (q, cond), block in rows.groupby(["questionnaire", "condition"], dropna=False,
                                             sort=False):
            answers = dict(zip(block["item"], block["score"].astype(int).tolist(), strict=True))
            r = stack.api.post(f"/participants/{p['id']}/surveys", headers=auth, json={
                "questionnaire": q, "answers": answers,
                "condition": None if pd.isna(cond) else cond})
            assert r.status_code == 201, r.text
        if code == "S01":
            stack.demos(p)
    return sid


def test_results_page_of_a_simulated_study(page, simulated) -> None:
    sign_in(page)
    page.goto(f"/studies/{simulated}/results")
    table = page.locator("#table-ii")
    table.wait_for()
    assert "Ours-SC" in table.inner_text()
    # the figures are drawn on request (Table II recomputes the tests): slow on a busy machine
    page.wait_for_function("""() => ['likert-evaluation', 'table-ii'].every(n => {
        const i = document.querySelector(`img[alt="figure ${n}"]`);
        return i && i.complete && i.naturalWidth > 100; })""", timeout=240_000)
    shot(page, "dashboard_10_results")
    page.get_by_label("Zero method").select_option("pratt")
    page.get_by_label("Family").select_option("all")
    page.get_by_role("button", name="Recompute").click()
    page.locator("text=zero_method = pratt").wait_for()
    assert "family = all" in page.inner_text("main")
    shot(page, "dashboard_11_results_pratt_all")


def test_every_export_downloads_and_parses(page, simulated) -> None:
    sign_in(page)
    page.goto(f"/studies/{simulated}/results")
    links = page.locator("a[download]")
    names = [links.nth(i).inner_text() for i in range(links.count())]
    assert names == ["answers-long.csv", "answers-wide.csv", "demonstrations.csv",
                     "evaluation-episodes.csv", "study.json", "minari.zip"]
    for name in names:
        with page.expect_download() as info:
            page.get_by_role("link", name=name).click()
        body = Path(info.value.path()).read_bytes()
        if name.endswith(".csv"):
            text = body.decode("utf-8")
            lines = [ln for ln in text.splitlines() if not ln.startswith("#")]
            rows = list(csv.DictReader(io.StringIO("\n".join(lines))))
            if name == "evaluation-episodes.csv":  # a simulated study has answers, no episodes
                assert rows == [] and lines[0].startswith("participant,condition,label_shown")
                continue
            assert rows, f"{name} has no rows"
            if name == "answers-long.csv":
                assert {r["participant"] for r in rows} == {
                    f"S{k + 1:02d}" for k in range(N_SIMULATED)}
            if name == "demonstrations.csv":
                assert len(rows) == len(room_strokes())
        elif name == "study.json":
            data = json.loads(body)
            assert data["study"]["id"] == simulated
            assert len(data["tables"]["demonstrations"]["rows"]) == len(room_strokes())
        else:
            with zipfile.ZipFile(io.BytesIO(body)) as z:
                assert z.testzip() is None and any(n.endswith(".hdf5") or "data" in n
                                                   for n in z.namelist())
    shot(page, "dashboard_12_exports")
