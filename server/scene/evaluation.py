"""The evaluation session of one connected participant (seed paper, the second appointment).

For each condition in the participant's recorded order, and each layout and scenario: the
stored episode plays at real speed (the evaluation's recorded ``playback_speed``), seen from the
person's eyes by default, with a head turn and an overview; *Watch again* replays it and *Next*
moves on. After a condition's episodes comes its Q1-Q3 survey, at the end the
personalisation-importance questionnaire and a thank-you screen.

Blinding: the participant sees only the label ("Robot B"); nothing sent to the browser (text,
GUI label, scene node name) names an approach. Where the participant is lives in the database
(``Evaluation.cursor``), committed before the scene moves on, so a reload resumes at the same
episode and a killed server loses no answer.
"""

from __future__ import annotations

import dataclasses
import logging
import math
import threading

import numpy as np
import viser
from viser._gui_handles import GuiProgressBarHandle  # not re-exported by viser 1.1.1

from server.db import session_scope
from server.errors import AppError
from server.models import Participant
from server.models.evaluation import Evaluation
from server.scene import screens
from server.scene.keys import SessionKeys, hand_key
from server.scene.player import EpisodePlayer
from server.scene.scene_math import camera_preset
from server.scene.stage import Stage, build_stage
from server.services import evaluation as service
from sim.layout import get_layout
from sim.robot import DT
from study.protocol import EvaluationPlan, EvaluationStep
from study.questionnaires import EVALUATION, PERSONALISATION_IMPORTANCE

log = logging.getLogger(__name__)

VIEW_LABELS = {"eye": "Your eyes", "overview": "Overview"}  # eye view first: the default
HEAD_TURN = math.radians(35.0)  # one press of a look-left/right button
HEAD_LIMIT = math.radians(105.0)  # about as far as a head and shoulders turn
THANKS = ("**Thank you!** All your answers are saved. The experimenter will tell you what "
          "comes next; you can close this page now.")
THANKS_WATCHED = ("**Thank you!** You have watched every robot. The experimenter will tell "
                  "you what comes next; you can close this page now.")  # no questions asked
PENDING = ("**Your next appointment is pending.** The experimenter will open it when it is "
           "time; until then there is nothing to do here. You can close this page.")
INTRO = """\
You will now watch a robot drive past you, several times, {where}. You stand
where the person stands. There are **three robots**, called Robot A, B and C; each one drives in
its own way. You watch one robot in every situation{then}.

- The view is from **your eyes**. *Look left* / *Look right* turn your head; *Overview* shows
  the whole floor.
- *Watch again* replays the drive. Press **Next** when you have seen it.

Your progress is saved: after a reload you continue where you were."""


def intro_text(plan: EvaluationPlan) -> str:
    """The introduction, naming the evaluation's layouts and the questions it asks."""
    where = " and ".join(f"in a {name}" for name in plan.layouts)
    then = ", then answer three questions about it" if plan.surveys else ""
    return INTRO.format(where=where, then=then)


def thanks_text(plan: EvaluationPlan) -> str:
    """The closing screen's text: "answers are saved" only where the session asked some."""
    return THANKS if plan.asks_answers else THANKS_WATCHED


def route(client: viser.ClientHandle, db_url: str, participant_id: int, *,
          keys: SessionKeys | None = None):
    """The session for a connecting client whose participant (identified by the scene server:
    live, invite not expired) is at their second appointment: an :class:`EvaluationSession`
    once the experimenter opened it, a :class:`PendingScreen` once the demonstrations are done
    and it is not open; None otherwise (the demonstration session takes the client)."""
    from server.scene.demo_progress import load_demo_progress

    with session_scope(db_url) as db:
        p = db.get(Participant, participant_id)
        if p is None or p.withdrawn_at is not None or p.consent_at is None:
            return None
        ev = service.get_evaluation(db, p)
        if ev is not None and ev.opened_at is not None:
            session = EvaluationSession(client, db_url, p.id, keys=keys)
        elif load_demo_progress(db, p).finished:
            session = PendingScreen(client, p.id, keys=keys)
        else:
            return None
    session.start()
    return session


class PendingScreen:
    """The invite link between the two appointments: a message, nothing else."""

    def __init__(self, client: viser.ClientHandle, participant_id: int, *,
                 keys: SessionKeys | None = None) -> None:
        self.client, self.participant_id, self.state = client, participant_id, "pending"
        self.keys = keys

    def start(self) -> None:
        screens.message(self.client, "Next appointment pending", PENDING)
        hand_key(self.client, self.keys, self.participant_id)

    def close(self) -> None:
        """Nothing runs."""


@dataclasses.dataclass
class Panel:
    title: viser.GuiMarkdownHandle
    progress: GuiProgressBarHandle
    view: viser.GuiButtonGroupHandle
    left: viser.GuiButtonHandle
    right: viser.GuiButtonHandle
    status: viser.GuiMarkdownHandle
    again: viser.GuiButtonHandle
    next: viser.GuiButtonHandle


class EvaluationSession:
    """Drives one client through the participant's evaluation session."""

    def __init__(self, client: viser.ClientHandle, db_url: str, participant_id: int, *,
                 keys: SessionKeys | None = None) -> None:
        self.client, self.db_url, self.participant_id = client, db_url, participant_id
        self.keys = keys
        self.state = "starting"
        self.cursor = 0  # the plan step on screen (the DB's cursor when it was shown)
        self.stage: Stage | None = None
        self.place: tuple[str, int] | None = None
        self.panel: Panel | None = None
        self.player: EpisodePlayer | None = None
        self.poses: np.ndarray | None = None
        self.view, self.head = "eye", 0.0
        self.labels: dict[str, str] = {}
        self.speed, self.total = 1.0, 0
        self.intro, self.thanks = INTRO, THANKS
        self._lock = threading.RLock()

    # -- start and steps ------------------------------------------------------------------------
    def _evaluation(self, db) -> Evaluation:
        ev = service.get_evaluation(db, db.get(Participant, self.participant_id))
        if ev is None:
            raise AppError("no evaluation")
        return ev

    def start(self) -> None:
        with session_scope(self.db_url) as db:
            ev = self._evaluation(db)
            self.labels, self.speed = dict(ev.labels), float(ev.playback_speed)
            plan = service.plan_of(ev)
            self.total = len(plan.steps)
            self.intro, self.thanks = intro_text(plan), thanks_text(plan)
            finished = ev.finished_at is not None
            if not finished:
                service.start_session(db, ev=ev)
        screens.panel_note(self.client, "**Robot navigation study: second part**")
        if finished:
            self._thanks()
            hand_key(self.client, self.keys, self.participant_id)
            return
        hand_key(self.client, self.keys, self.participant_id)
        self.state = "intro"
        modal = self.client.gui.add_modal("Watching the robots")
        with modal:
            self.client.gui.add_markdown(self.intro)
            go = self.client.gui.add_button("Continue" if self._cursor() else "Start")

        @go.on_click
        def _(_: viser.GuiEvent) -> None:
            modal.close()
            self.show_current()

    def _cursor(self) -> int:
        with session_scope(self.db_url) as db:
            return self._evaluation(db).cursor

    def show_current(self) -> None:
        """Show the step the database says the participant is at."""
        with self._lock:
            with session_scope(self.db_url) as db:
                ev = self._evaluation(db)
                self.cursor = ev.cursor
                plan = service.plan_of(ev)
                step = plan.steps[ev.cursor] if ev.cursor < len(plan.steps) else None
                episode = None
                if step is not None and step.kind == "episode":
                    ep = service.episode_for(db, ev, step)
                    episode = (ep.id, np.asarray(ep.trajectory, np.float64)[:, 1:4],
                               self._progress_text(step, plan))
            if step is None:
                self._thanks()
            elif step.kind == "episode":
                self._episode(step, *episode)
            else:
                self._survey(step)

    def _progress_text(self, step: EvaluationStep, plan: EvaluationPlan) -> str:
        k, n = plan.situation(step)  # of the evaluation's own layouts only
        return (f"**{self.labels[step.condition]}**, situation {k} of {n}  \n"
                f"Robot {step.position} of {len(self.labels)}")

    def _episode(self, step: EvaluationStep, episode_id: int, poses: np.ndarray,
                 title: str) -> None:
        layout = get_layout(step.layout)
        scenario = layout.scenario(step.scenario)
        if self.place != (step.layout, step.scenario):
            self._teardown_stage()
            # neutral node names only (``/world/...``): viser sends them to the browser
            self.stage = build_stage(self.client, layout, scenario)
            self.place = (step.layout, step.scenario)
        if self.panel is None:
            self.panel = self._build_panel()
        self.episode_id, self.poses = episode_id, poses
        self.panel.title.content = title
        self.panel.progress.value = 100.0 * self.cursor / self.total
        self.head = 0.0
        self._set_view(self.view)
        self._play()

    def _build_panel(self) -> Panel:
        gui = self.client.gui
        title = gui.add_markdown("")
        progress = gui.add_progress_bar(0.0)
        view = gui.add_button_group("View", list(VIEW_LABELS.values()))
        left = gui.add_button("Look left")
        right = gui.add_button("Look right")
        status = gui.add_markdown("")
        again = gui.add_button("Watch again", disabled=True)
        nxt = gui.add_button("Next", color="green", disabled=True)

        @view.on_click
        def _(_: viser.GuiEvent) -> None:
            self.head = 0.0
            self._set_view(next(k for k, v in VIEW_LABELS.items() if v == view.value))

        left.on_click(lambda _: self._turn(+1))
        right.on_click(lambda _: self._turn(-1))
        again.on_click(lambda _: self._again())
        nxt.on_click(lambda _: self._next())
        return Panel(title, progress, view, left, right, status, again, nxt)

    # -- camera -----------------------------------------------------------------------------------
    def _set_view(self, name: str) -> None:
        if self.stage is None:
            return
        self.view = name
        cam = camera_preset("human" if name == "eye" else "overview", self.stage.layout,
                            self.stage.scenario, aspect=self.client.camera.aspect or 1.6)
        look = cam.look_at
        if name == "eye" and self.head:
            # a head turn: the look-at point swung about the vertical through the eye
            dx, dy = look[0] - cam.position[0], look[1] - cam.position[1]
            c, s = math.cos(self.head), math.sin(self.head)
            look = (cam.position[0] + c * dx - s * dy, cam.position[1] + s * dx + c * dy, look[2])
        if self.panel is not None:
            for h in (self.panel.left, self.panel.right):
                h.disabled = name != "eye"
        self.stage.see_through(cam.position if name == "overview" else None)
        with self.client.atomic():
            self.client.camera.up_direction = cam.up
            self.client.camera.position = cam.position
            self.client.camera.look_at = look

    def _turn(self, sign: int) -> None:
        if self.view == "eye":
            self.head = max(-HEAD_LIMIT, min(HEAD_LIMIT, self.head + sign * HEAD_TURN))
            self._set_view("eye")

    # -- playback ---------------------------------------------------------------------------------
    def _play(self) -> None:
        assert self.stage is not None and self.panel is not None and self.poses is not None
        self.state = "playing"
        self.panel.again.disabled = True
        self.panel.status.content = "The robot is driving ..."
        try:
            with session_scope(self.db_url) as db:
                ev = self._evaluation(db)
                ep = db.get(service.EvaluationEpisode, self.episode_id)
                service.record_view(db, ev=ev, episode=ep, view=self.view)
        except AppError:
            log.info("view of episode %s not recorded", self.episode_id)
        self.stage.reset_robot()
        # its own thread: an episode lasts up to a minute and must never block a callback
        self.player = EpisodePlayer(self.client, self.stage.robot, self.poses, DT,
                                    time_scale=self.speed, on_done=self._played).start()

    def _played(self, completed: bool) -> None:
        with self._lock:
            if self.state != "playing" or self.panel is None:
                return
            self.state = "watched"
            self.panel.status.content = "Watch it again, or press **Next**."
            self.panel.again.disabled = False
            self.panel.next.disabled = False

    def _again(self) -> None:
        with self._lock:
            if self.state == "watched":
                self._play()

    def _next(self) -> None:
        with self._lock:
            if self.state != "watched":
                return
            self.state = "saving"
            self.panel.next.disabled = True
            with session_scope(self.db_url) as db:
                service.advance(db, ev=self._evaluation(db), at=self.cursor)  # commits
            self.show_current()

    # -- questionnaires and end -------------------------------------------------------------------
    def _survey(self, step: EvaluationStep) -> None:
        self._stop_player()
        self._teardown_stage()
        self.client.gui.reset()
        self.panel = None
        self.state = "survey" if step.kind == "survey" else "final"
        if step.kind == "survey":
            label = self.labels[step.condition]
            q = dataclasses.replace(EVALUATION, title=f"{label}: {EVALUATION.title}")
            note = f"**About {label}**, the robot you just watched."
        else:
            q = PERSONALISATION_IMPORTANCE
            note = "**Last questions**, about robots in general."
        screens.panel_note(self.client, note)
        screens.panel_note(self.client, f"Step {self.cursor + 1} of {self.total}")
        at = self.cursor

        def submit(answers: dict[str, int]) -> str | None:
            try:
                with session_scope(self.db_url) as db:
                    service.submit_rating(db, ev=self._evaluation(db), at=at, answers=answers)
            except AppError as err:
                return str(err)
            self.show_current()  # only now, after the commit, does the scene move on
            return None

        screens.questionnaire(self.client, q, submit)

    def _thanks(self) -> None:
        self._stop_player()
        self._teardown_stage()
        self.panel = None
        self.state = "done"
        screens.message(self.client, "Thank you", self.thanks)

    def _stop_player(self) -> None:
        if self.player is not None:
            self.player.stop()
            self.player = None

    def _teardown_stage(self) -> None:
        if self.stage is not None:
            self.stage.remove()
            self.stage = None
        self.place = None

    def close(self) -> None:
        """The client left: stop the playback. The session stays open for a reload; where
        the participant is, is in the database already."""
        self.state = "closed"
        self._stop_player()
