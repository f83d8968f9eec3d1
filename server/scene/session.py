"""The demonstration session of one connected participant.

consent -> instructions -> for every (layout, scenario) pair: draw -> replay -> Keep / Redo,
until the study's plan has its kept demos for every scenario -> demo_interface questionnaire ->
thank-you. What is done comes from the database (:mod:`server.scene.demo_progress`), so a reload
resumes where the participant was. All writes go through ``server.services``.
"""

from __future__ import annotations

import logging
import math
import threading

import viser

from demos.processing import DemoRejected, ProcessedDemo, process_stroke
from demos.stroke import Stroke
from server.db import session_scope
from server.errors import AppError, NotFound
from server.models import Participant
from server.scene import screens, views
from server.scene.demo_progress import DemoProgress, load_demo_progress
from server.scene.drawing import Drawing
from server.scene.keys import SessionKeys, hand_key
from server.scene.panel import (
    REPLAY_SPEED_LABELS,
    DrawingPanel,
    add_speed_commands,
    build_panel,
    speed_text,
)
from server.scene.player import EpisodePlayer
from server.scene.scene_math import DEFAULT_SPEED, VIEWS
from server.scene.stage import Stage, build_stage, mark_problems
from server.services import demos, membership, participants, sessions, study_plan, surveys
from sim.layout import get_layout
from sim.robot import DT
from study.questionnaires import DEMO_INTERFACE

log = logging.getLogger(__name__)

INVALID_LINK = ("This link is no longer valid. It may be mistyped, or the participation it "
                "belonged to has ended. Please contact the experimenter.")
THANKS = "Your demonstrations and answers are saved. You can close this page now."
THANKS_DEMOS = "Your demonstrations are saved. You can close this page now."  # no questions
TRAIL = "/replay/trail"
WATCH_EVERY = 2.0  # (decision) s between checks that the participant still exists (withdrawal)
HEAD_TURN = math.radians(30.0)  # one press of a head-turn button in the human's eye view
_WATCHED_RANK = {"skipped": 0, "fast": 1, "full": 2}


class DemoSession:
    """Drives one client through the demonstration session.

    Args:
        client: the connected viewer.
        db_url: the database (``settings.db_url``).
        time_scale: replay speed-up; 1.0 (real time) for participants, larger in tests.
    """

    def __init__(self, client: viser.ClientHandle, db_url: str, *,
                 time_scale: float = 1.0, keys: SessionKeys | None = None) -> None:
        self.client, self.db_url, self.time_scale, self.keys = client, db_url, time_scale, keys
        self.participant_id: int | None = None
        self.session_id: int | None = None
        self.state = "identifying"
        self.stage: Stage | None = None
        self.drawing: Drawing | None = None
        self.panel: DrawingPanel | None = None
        self.player: EpisodePlayer | None = None
        self.demo: ProcessedDemo | None = None
        self.stroke: Stroke | None = None
        self.rejection: DemoRejected | None = None
        self.watched: str | None = None  # how this demo's replay was seen (best of all plays)
        self.view = "overview"
        self.camera_pose = None  # the CameraPose last sent (tests wait for the browser there)
        self.pair: tuple[str, int] | None = None
        self._lock = threading.RLock()  # state changes: GUI callbacks run in a thread pool
        self._closed = threading.Event()

    # -- identification, consent, withdrawal ---------------------------------------------------
    def start_for(self, participant: Participant) -> None:
        """Start for an identified participant (the scene server checked the link is live)."""
        self.participant_id = participant.id
        threading.Thread(target=self._watch, name="scene-watch", daemon=True).start()
        screens.panel_note(self.client, "**Robot navigation study**")
        hand_key(self.client, self.keys, participant.id)  # a reload needs no invite token
        if participant.consent_at is None:
            self.state = "consent"
            with session_scope(self.db_url) as db:  # the study's own text, when it has one
                text = membership.options(db, study_id=participant.study_id).consent_text
                default = screens.consent_text(
                    study_plan.chosen_layouts(db, study_id=participant.study_id),
                    questions=study_plan.asks(db, study_id=participant.study_id,
                                              questionnaire=DEMO_INTERFACE.id))
            screens.consent(self.client, self._agreed, self._declined, text=text,
                            default=default)
        else:
            self._after_consent(show_instructions=True)

    def invalid(self) -> None:
        """The "link no longer valid" screen, nothing else."""
        self.state = "invalid"
        screens.message(self.client, "Link no longer valid", INVALID_LINK)

    def _watch(self) -> None:
        # Withdrawal deletes the participant's rows while they may be connected: poll, so the
        # scene shows the invalid-link screen instead of letting them draw for nothing. One
        # primary-key lookup per client every WATCH_EVERY s costs nothing next to a replay.
        while not self._closed.wait(WATCH_EVERY):
            if self.state in ("invalid", "done", "declined"):
                return
            if not self.alive():
                return

    def alive(self) -> bool:
        """Whether the participant still exists; if not, the invalid-link screen (once)."""
        if self.participant_id is None:
            return False
        with session_scope(self.db_url) as db:
            p = db.get(Participant, self.participant_id)
            ok = p is not None and p.withdrawn_at is None
        if not ok:
            self._withdrawn()
        return ok

    def _withdrawn(self) -> None:
        with self._lock:
            if self.state == "invalid":
                return
            log.info("scene: participant of client %d is gone (withdrawn)", self.client.client_id)
            if self.player is not None:
                self.player.stop()
                self.player = None
            self._teardown_stage()
            self.panel = None
            self.session_id = None  # its rows are gone with the participant
            if self.keys is not None:
                self.keys.forget(self.participant_id)
            self.invalid()

    def _participant(self, db) -> Participant:  # NotFound once withdrawn
        return participants.get_participant(db, self.participant_id)

    def _agreed(self) -> None:
        try:
            with session_scope(self.db_url) as db:
                participants.record_consent(db, participant=self._participant(db))
        except NotFound:
            self._withdrawn()
            return
        self._after_consent(show_instructions=True)

    def _declined(self) -> None:
        self.state = "declined"
        screens.message(self.client, "No consent", "You did not agree to take part, so nothing "
                        "was recorded. You can close this page.")

    def _progress(self, *, record: bool = False) -> DemoProgress:
        with session_scope(self.db_url) as db:
            return load_demo_progress(db, self._participant(db), record=record)

    def _after_consent(self, *, show_instructions: bool) -> None:
        progress = self._progress()
        if progress.finished:
            self.state = "done"
            screens.message(self.client, "Thank you",
                            THANKS if progress.ask_questionnaire else THANKS_DEMOS)
            return
        with session_scope(self.db_url) as db:
            self.session_id = sessions.start_session(db, participant=self._participant(db),
                                                     kind="demonstration").id
        if progress.current is None:
            self._questionnaire(progress)
        elif show_instructions:
            self.state = "instructions"
            screens.instructions(self.client, self._next_pair)
        else:
            self._next_pair()

    # -- pairs and drawing --------------------------------------------------------------------
    def _next_pair(self) -> None:
        """Show the first pair that still needs demos (from the DB, in the participant's
        recorded order), or the questionnaire."""
        try:
            progress = self._progress(record=True)
        except NotFound:
            self._withdrawn()
            return
        with self._lock:
            if progress.current is None:
                self._teardown_stage()
                self._questionnaire(progress)
                return
            layout_name, scenario_id = progress.current
            layout = get_layout(layout_name)
            if self.pair != progress.current:
                if self.pair is not None and self.pair[0] != layout_name:
                    self.client.add_notification(
                        f"Now: the {layout_name}", f"The next situations are in the "
                        f"{layout_name}.", color="blue", auto_close_seconds=6.0)
                self._teardown_stage()
                self.stage = build_stage(self.client, layout, layout.scenario(scenario_id))
                self.drawing = Drawing(self.client, self.stage.floor, layout,
                                       speed=DEFAULT_SPEED, view=self._camera_view,
                                       on_change=self._path_changed)
                if self.panel is None:
                    self.panel = build_panel(self.client.gui)
                    self._wire(self.panel)
                self.pair = progress.current
                self._set_view("overview")
            assert self.panel is not None and self.drawing is not None
            scenario = layout.scenario(scenario_id)
            self.panel.title.content = (
                f"**{progress.label()}**  \n<span style='color:{scenario.color}'>&#9679;</span> "
                f"person: {scenario.label}")
            self.panel.progress.value = progress.percent
            self._start_drawing()

    def _wire(self, panel: DrawingPanel) -> None:
        gui = self.client.gui

        @panel.speed.on_update
        async def _(_: viser.GuiEvent) -> None:
            self._set_speed(float(panel.speed.value), move_slider=False)

        add_speed_commands(gui, self._set_speed,
                           lambda: self.drawing.speed if self.drawing else DEFAULT_SPEED)

        @panel.view.on_click
        def _(_: viser.GuiEvent) -> None:
            self._set_view(next(k for k, v in VIEWS.items() if v == panel.view.value))

        panel.turn_left.on_click(lambda _: self._turn_head(HEAD_TURN))
        panel.turn_right.on_click(lambda _: self._turn_head(-HEAD_TURN))
        panel.undo.on_click(lambda _: self.drawing.undo() if self.state == "drawing" else None)
        panel.clear.on_click(lambda _: self.drawing.clear() if self.state == "drawing" else None)
        panel.replay.on_click(lambda _: self._replay())

        @panel.replay_speed.on_click
        def _(_: viser.GuiEvent) -> None:
            if self.player is not None:
                self.player.speedup = REPLAY_SPEED_LABELS[panel.replay_speed.value]

        panel.skip.on_click(lambda _: self.player.skip() if self.player is not None else None)
        panel.keep.on_click(lambda _: self._keep())
        panel.redo.on_click(lambda _: self._redo())
        panel.again.on_click(lambda _: self._watch_again())
        panel.help.on_click(lambda _: screens.instructions(self.client, lambda: None,
                                                           button="Back to drawing"))

    def _set_speed(self, value: float, *, move_slider: bool = True) -> None:
        if self.drawing is None or self.state != "drawing" or self.panel is None:
            return
        self.drawing.speed = value
        self.panel.speed_now.content = speed_text(value)
        if move_slider:
            self.panel.speed.value = value

    def _set_view(self, name: str) -> None:
        if self.stage is None:
            return
        # the pose first, then the name: whoever sees the new name finds its pose
        self.camera_pose = views.apply(self.client, self.stage, name)
        self.view = name
        self.stage.see_through(self.camera_pose.position if name == "overview" else None)
        if self.panel is not None:
            self.panel.view.label = f"View: {VIEWS[name]}"  # the active one, marked
            self.panel.turn_left.visible = self.panel.turn_right.visible = name == "human"

    def _turn_head(self, angle: float) -> None:
        if self.stage is not None and self.view == "human":
            views.turn_head(self.client, angle)

    def _camera_view(self) -> str:
        """The view the camera really is in now (recorded with every drawn point)."""
        return self.view if self.stage is None else views.real_view(self.client, self.stage)

    def _start_drawing(self) -> None:
        assert self.panel is not None and self.drawing is not None and self.stage is not None
        self.state = "drawing"
        self.watched, self.rejection = None, None
        self.stage.reset_robot()
        mark_problems(self.client, [])
        self.drawing.clear()
        self.drawing.rejected_points = 0
        self._set_speed(DEFAULT_SPEED)  # every demonstration starts at the study's default
        self.panel.status.content = ""
        # Listening first, then the controls: by the time the browser shows them (messages
        # arrive in order), the floor already takes drags.
        self.drawing.enable()
        self._show(drawing=True)

    def _show(self, *, drawing: bool = False, replay: bool = False, review: bool = False,
              rejected: bool = False) -> None:
        """Show the controls of one phase (none at all while computing)."""
        p = self.panel
        assert p is not None
        for h in p.drawing_controls():
            h.visible = drawing
        p.replay_speed.visible = p.skip.visible = replay
        p.keep.visible = p.again.visible = review
        p.redo.visible = review or rejected

    def _path_changed(self) -> None:
        if self.panel is None or self.drawing is None:
            return
        n = len(self.drawing.points())
        self.panel.replay.disabled = n < 2
        self.panel.undo.disabled = self.panel.clear.disabled = n == 0
        off = self.drawing.rejected_points
        if off and self.state == "drawing":
            self.panel.status.content = (
                f"{off} pointer position(s) off the floor were left out of your path.")

    # -- replay, keep, redo -------------------------------------------------------------------
    def _replay(self) -> None:
        if not self.alive():
            return
        with self._lock:
            if self.state != "drawing" or self.drawing is None or self.pair is None:
                return
            pts = self.drawing.points()
            if len(pts) < 2:
                self.panel.status.content = "Draw a path first: drag on the floor."
                return
            self.state = "processing"
            self.drawing.disable()  # no drawing while the robot drives
            self._show()  # nothing to press while computing
            self.panel.status.content = "Computing the robot's trajectory ..."
            self.stroke = Stroke(layout=self.pair[0], scenario=self.pair[1],
                                 points=pts.tolist(), view=self.drawing.view())
        off = self.drawing.rejected_points
        dropped = (f" ({off} pointer position(s) off the floor were left out.)" if off else "")
        try:
            # pure; the same processing as Keep, plus the scene's end-at-the-cone rule
            self.demo = process_stroke(self.stroke, require_goal=True)
        except DemoRejected as rejection:
            self.state = "rejected"
            self.demo, self.rejection = None, rejection
            items = "\n".join(f"{i}. {p.reason}" for i, p in enumerate(rejection.problems, 1))
            self.panel.status.content = (f"**This path cannot be used.** The numbered red "
                                         f"marks show where:\n\n{items}{dropped}")
            mark_problems(self.client, [p.where for p in rejection.problems])
            self.client.add_notification(
                "Path rejected", f"{len(rejection.problems)} problem(s): see the panel.",
                color="red", auto_close_seconds=8.0)
            self._show(rejected=True)
            return
        self._play(dropped)

    def _play(self, note: str = "") -> None:
        assert self.demo is not None and self.stage is not None and self.panel is not None
        self.state = "replay"
        self.panel.status.content = (
            f"The robot drives your path ({self.demo.summary.duration_s:.0f} s, closest to the "
            f"person {self.demo.summary.min_human_distance_m:.2f} m) ...{note}")
        self.panel.replay_speed.value = next(iter(REPLAY_SPEED_LABELS))
        self._show(replay=True)
        self.stage.reset_robot()
        # Its own thread: a replay lasts many seconds and must never block a viser callback.
        self.player = EpisodePlayer(self.client, self.stage.robot, self.demo.path, DT,
                                    time_scale=self.time_scale, trail=TRAIL,
                                    trail_color=(90, 90, 100), on_done=self._replay_done)
        self.player.start()

    def _replay_done(self, completed: bool) -> None:
        with self._lock:
            if self.state != "replay" or self.panel is None or self.player is None:
                return
            seen = self.player.watched if completed else "skipped"
            if self.watched is None or _WATCHED_RANK[seen] > _WATCHED_RANK[self.watched]:
                self.watched = seen
            self.state = "review"
            self.panel.status.content = "Keep this demonstration, or redo it?"
            self._show(review=True)

    def _watch_again(self) -> None:
        with self._lock:
            if self.state == "review":
                self._play()

    def _keep(self) -> None:
        if not self.alive():
            return
        with self._lock:
            if self.state != "review" or self.stroke is None:
                return
            self.state = "saving"
            self.panel.keep.disabled = True
            stroke = self.stroke.model_copy(update={"replay": self.watched})
            try:
                with session_scope(self.db_url) as db:
                    demos.submit_demo(db, participant=self._participant(db), stroke=stroke,
                                      session_id=self.session_id)  # commits
            except NotFound:  # withdrawn between the check and the write
                self._withdrawn()
                return
            except AppError as err:
                self.state = "review"
                self.panel.status.content = f"**Not saved:** {err}"
                return
            finally:
                if self.panel is not None:
                    self.panel.keep.disabled = False
            # Only now, after the commit, tell the participant.
            self.client.add_notification("Saved", "Your demonstration is saved.",
                                         color="green", auto_close_seconds=3.0)
            self._clear_replay()
            self._next_pair()

    def _redo(self) -> None:
        if not self.alive():
            return
        with self._lock:
            if self.state not in ("review", "rejected"):
                return
            self._clear_replay()  # nothing was stored; the stroke is dropped
            if self.view == "human":
                self._set_view("overview")  # back to a view with the robot and the goal
            self._start_drawing()

    def _clear_replay(self) -> None:
        if self.player is not None:
            self.player.stop()
            self.player = None
        self.client.scene.remove_by_name(TRAIL)
        mark_problems(self.client, [])
        self.stroke, self.demo = None, None

    # -- questionnaire and end ----------------------------------------------------------------
    def _questionnaire(self, progress: DemoProgress) -> None:
        if not progress.ask_questionnaire:  # the study did not choose it: the session is over
            self._submit_answers(None)
            return
        self.state = "questionnaire"
        self.panel = None
        self.client.gui.reset()
        screens.panel_note(self.client, "**Almost done:** three short questions.")
        screens.questionnaire(self.client, DEMO_INTERFACE, self._submit_answers)

    def _submit_answers(self, answers: dict[str, int] | None) -> str | None:
        """Store the answers (None: none asked) and end the sitting."""
        try:
            with session_scope(self.db_url) as db:
                participant = self._participant(db)
                if answers is not None:
                    surveys.submit_answers(db, participant=participant,
                                           questionnaire=DEMO_INTERFACE.id, answers=answers,
                                           session_id=self.session_id)
                if self.session_id is not None:
                    sessions.end_session(db, participant=participant, session_id=self.session_id)
        except NotFound:
            self._withdrawn()
            return None
        except AppError as err:
            return str(err)
        self.session_id = None
        self.state = "done"
        screens.message(self.client, "Thank you", THANKS if answers is not None else THANKS_DEMOS)
        return None

    def _teardown_stage(self) -> None:
        if self.drawing is not None:
            self.drawing.disable()
            self.drawing.hide()
            self.drawing = None
        if self.stage is not None:
            self.stage.remove()
            self.stage = None
        self.pair = None

    def close(self) -> None:
        """The client left: stop the replay and end an open session (the sitting is over)."""
        self._closed.set()
        if self.player is not None:
            self.player.stop()
        if self.session_id is not None and self.participant_id is not None:
            try:
                with session_scope(self.db_url) as db:
                    sessions.end_session(db, participant=self._participant(db),
                                     session_id=self.session_id)
            except AppError:
                log.info("session %s not ended: participant gone", self.session_id)
            self.session_id = None
