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
from tests.browser.conftest import scroll_to, shot, wait_for
from tests.server._procs import TINY, free_port, room_strokes, start_worker

PASSWORD = "dashboard password 1"
VIEW = {"width": 1280, "height": 800}
N_SIMULATED = 12


@dataclass
class Stack:
    base: str
    api: httpx.Client
    exp: dict[str, str]
    settings: object = None  # the served app's (its database is this process's to read)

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
            yield Stack(base, api, {"Authorization": f"Bearer {r.json()['token']}"}, settings)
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


def test_training_with_overrides_progress_and_curve_advance_then_cancel(page, stack,
                                                                      trained) -> None:
    """Started from the dashboard's form with field overrides (a wrong one first: the REST
    API's message); its progress bar and live curve advance without a reload; then cancel."""
    slow = {**TINY, "epochs": 60, "steps_per_epoch": 400}
    sign_in(page)
    page.goto(f"/participants/{trained['id']}")
    page.evaluate("window.__same_document = true")  # gone if the page reloads
    page.get_by_label("Layout", exact=True).select_option("room")
    page.locator("summary", has_text="Override individual fields").click()
    page.get_by_label("Epochs", exact=True).fill("0")
    page.get_by_role("button", name="Start training").click()
    err = page.locator("#train-error")
    err.wait_for()
    assert err.inner_text() == "overrides: epochs must be positive, got 0"
    page.get_by_label("Epochs", exact=True).fill(str(slow["epochs"]))  # the form kept its values
    page.get_by_label("Interactions per epoch").fill(str(slow["steps_per_epoch"]))
    page.get_by_label("Other fields, one per line: name = value").fill("\n".join(
        f"{k} = {json.dumps(v)}" for k, v in slow.items()
        if k not in ("epochs", "steps_per_epoch")))
    page.get_by_role("button", name="Start training").click()
    queued = page.get_by_role("status").filter(has_text="queued")
    queued.wait_for()
    job = int(re.search(r"Training job (\d+) queued", queued.inner_text()).group(1))
    assert stack.api.get(f"/training-jobs/{job}", headers=stack.exp).json()["progress"][
        "total"] == slow["epochs"]
    bar = page.get_by_label(f"training job {job} progress")
    bar.wait_for(timeout=120_000)
    curve = page.locator(f"#curve-{job} svg.curve")
    curve.wait_for(timeout=120_000)
    first = int(curve.get_attribute("data-epochs"))
    page.wait_for_function(
        f"""() => {{ const b = document.querySelector('[aria-label="training job {job} progress"]');
                   const c = document.querySelector('#curve-{job} svg.curve');
                   return b && c && Number(b.value) >= {first + 2}
                          && Number(c.dataset.epochs) >= {first + 2}; }}""", timeout=120_000)
    points = curve.locator("polyline[data-series=success_rate]").get_attribute("data-points")
    assert int(points) >= first + 2  # one point per epoch row
    assert page.evaluate("window.__same_document") is True
    assert "ETA" in page.locator(f"#job-{job}").inner_text()
    scroll_to(page, "#train-h")
    shot(page, "dashboard_06_training_progress")
    page.get_by_role("button", name=f"Cancel job {job}").click()
    page.locator(f"#job-{job}", has_text="cancelled").wait_for(timeout=120_000)
    assert page.evaluate("window.__same_document") is True
    scroll_to(page, "#train-h")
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
    scroll_to(page, "#demo-h")
    shot(page, "dashboard_08_participant_demo_plots")


def test_replay_a_demo_from_the_keyboard(page, trained) -> None:
    sign_in(page)
    page.goto(f"/participants/{trained['id']}")
    button = page.get_by_role("button", name=re.compile(r"^Replay demo \d+$")).first
    demo = int(button.inner_text().rsplit(" ", 1)[1])
    button.focus()
    page.keyboard.press("Enter")
    fig = page.locator(f"#replay-{demo}")
    fig.wait_for()
    n = len(json.loads(fig.get_attribute("data-frames")))
    start = page.locator(f"#replay-{demo} circle.robot").get_attribute("cx")
    page.get_by_label("Speed", exact=True).first.select_option("4")
    play = page.get_by_role("button", name=f"Play replay of demo {demo}")
    play.focus()
    page.keyboard.press("Space")
    page.wait_for_function(f"() => Number(document.querySelector('#replay-{demo}').dataset"
                           f".frame) >= {n // 2}")
    page.get_by_role("button", name=f"Pause replay of demo {demo}").press("Enter")
    assert fig.get_attribute("data-state") == "paused"
    assert page.locator(f"#replay-{demo} circle.robot").get_attribute("cx") != start
    trail = page.locator(f"#replay-{demo} polyline.trail").get_attribute("points").split()
    assert len(trail) == int(fig.get_attribute("data-frame")) + 1 >= n // 2
    img = page.locator(f"#replay-{demo} .replay-stage img").bounding_box()
    overlay = page.locator(f"#replay-{demo} svg.replay-overlay").bounding_box()
    assert img == overlay  # the moving robot is drawn on the plot's own pixels
    scroll_to(page, f"#replay-{demo}")
    shot(page, "dashboard_13_demo_replay")
    pos = page.get_by_label("Position", exact=True).first
    pos.focus()
    page.keyboard.press("End")  # the slider moves the robot to the end, from the keyboard
    assert fig.get_attribute("data-frame") == str(n - 1)
    page.keyboard.press("Home")
    assert fig.get_attribute("data-frame") == "0"
    play.press("Enter")
    page.wait_for_function(f"() => document.querySelector('#replay-{demo}').dataset.state"
                           " === 'ended'", timeout=120_000)
    assert fig.get_attribute("data-frame") == str(n - 1)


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


def _session(stack, participant_id: int, answers: tuple[int, int, int], upto: int) -> None:
    """The participant watches and rates, through the evaluation service as the scene does."""
    from server.db import session_scope
    from server.models.evaluation import Evaluation
    from server.services import evaluation
    from study.questionnaires import EVALUATION, PERSONALISATION_IMPORTANCE

    with session_scope(stack.settings.db_url) as db:
        ev = db.query(Evaluation).filter_by(participant_id=participant_id).one()
        evaluation.start_session(db, ev=ev)
        plan = evaluation.plan_of(ev)
        while ev.cursor < min(upto, len(plan.steps)):
            step = plan.steps[ev.cursor]
            if step.kind == "episode":
                evaluation.record_view(db, ev=ev, view="eye",
                                       episode=evaluation.episode_for(db, ev, step))
                evaluation.advance(db, ev=ev, at=ev.cursor)
            else:
                q = EVALUATION if step.kind == "survey" else PERSONALISATION_IMPORTANCE
                evaluation.submit_rating(db, ev=ev, at=ev.cursor, answers=dict(zip(
                    [i.id for i in q.items], answers, strict=True)))


def test_evaluation_section_prepare_open_follow_and_real_robot(page, stack) -> None:
    from tests.fixtures.evaluation_policies import install

    sid = stack.api.post("/studies", json={"name": "Evaluation study"},
                         headers=stack.exp).json()["id"]
    p = stack.participant(sid)
    install(stack.settings, p["id"], preset="paper")  # real tiny policies, one per layout
    sign_in(page)
    page.goto(f"/studies/{sid}")
    page.get_by_role("button", name=f"Prepare the evaluation of {p['code']}").click()
    row = page.locator(f"#row-{p['code']}")
    row.filter(has_text="ready · 24 episodes").wait_for(timeout=300_000)  # the worker's task
    page.get_by_role("button", name=f"Open the evaluation session of {p['code']}").click()
    row.filter(has_text="open · watched 0 of 24 episodes").wait_for()
    shot(page, "dashboard_14_evaluation_grid")
    page.goto(f"/participants/{p['id']}")
    page.evaluate("window.__same_document = true")
    section = page.locator("#evaluation")
    scroll_to(page, "#evaluation")
    assert "Session open" in section.inner_text()
    _session(stack, p["id"], (4, 2, 5), upto=9 + 3)  # condition 1 rated, 3 of condition 2
    section.filter(has_text="watched 11 of 24 episodes · rated 8 of 24").wait_for()
    text = section.inner_text()
    assert "blinded until" in text and not re.search(r"\b(Ours|DWA|SC|collision|success)\b",
                                                     text)
    assert page.evaluate("window.__same_document") is True  # polled, not reloaded
    scroll_to(page, "#eval-h")
    shot(page, "dashboard_15_evaluation_blinded")
    _session(stack, p["id"], (3, 3, 3), upto=10 ** 6)
    page.locator("#eval-status strong", has_text=re.compile("^Finished$")).wait_for()
    assert re.search(r"Robot [ABC] = Ours", section.inner_text())
    scroll_to(page, "#eval-h")
    shot(page, "dashboard_16_evaluation_finished")
    # the real-robot run: marked done, then the answers entered from the keyboard
    rr = page.locator("#real-robot")
    page.get_by_role("button", name="Mark the real-robot run done").click()
    rr.filter(has_text="marked by").wait_for()
    for item, score in zip(("q1_comfort", "q2_preference_reflected", "q3_natural_transition"),
                           (4, 5, 3), strict=True):
        rr.locator(f'input[name="{item}"][value="{score}"]').check()
    page.get_by_role("button", name=f"Save {p['code']}'s real-robot answers").press("Enter")
    rr.filter(has_text="behalf").wait_for()
    assert page.evaluate("window.__same_document") is True  # swapped in place, not navigated
    scroll_to(page, "#real-robot")
    shot(page, "dashboard_17_real_robot")
    r = stack.api.get(f"/participants/{p['id']}/evaluation", headers=stack.exp).json()
    assert r["finished"] and r["steps_done"] == r["steps_total"]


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
