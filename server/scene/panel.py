"""The drawing screen's side panel: its GUI handles, built once per client.

Only the handles and their texts live here; what the buttons do is the session's
(:mod:`server.scene.session`).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import viser
from viser._gui_handles import GuiProgressBarHandle  # not re-exported by viser 1.1.1

from demos.processing import SPEED_MAX, SPEED_MIN
from server.scene.scene_math import (
    DEFAULT_SPEED,
    REPLAY_SPEEDUPS,
    SPEED_DOWN_KEY,
    SPEED_KEYS,
    SPEED_STEP,
    SPEED_UP_KEY,
    VIEWS,
    speed_rgb,
    step_speed,
)

REPLAY_SPEED_LABELS = {f"{k}×": k for k in REPLAY_SPEEDUPS}
TURN_LEFT, TURN_RIGHT = "◀ Turn head left", "Turn head right ▶"


def speed_legend() -> str:
    """The colours of the drawn path as a legend (slow ... fast), in the path's own colours."""
    stops = [SPEED_MIN, (SPEED_MIN + SPEED_MAX) / 2, SPEED_MAX]
    swatches = " ".join(
        f"<span style='color:rgb({r},{g},{b})'>&#9632;</span> {v:.2f}"
        for v, (r, g, b) in zip(stops, (speed_rgb(v).tolist() for v in stops), strict=True))
    return f"Path colour = speed (m/s): {swatches}"


def speed_text(speed: float) -> str:
    r, g, b = speed_rgb(speed).tolist()
    return (f"Speed now: <span style='color:rgb({r},{g},{b})'>&#9632;</span> "
            f"**{speed:.2f} m/s**")


@dataclass
class DrawingPanel:
    """GUI handles of the drawing screen (built once per client, updated per pair)."""

    title: viser.GuiMarkdownHandle
    progress: GuiProgressBarHandle
    hint: viser.GuiMarkdownHandle
    speed_now: viser.GuiMarkdownHandle
    legend: viser.GuiMarkdownHandle
    speed: viser.GuiSliderHandle
    view: viser.GuiButtonGroupHandle
    turn_left: viser.GuiButtonHandle
    turn_right: viser.GuiButtonHandle
    undo: viser.GuiButtonHandle
    clear: viser.GuiButtonHandle
    replay: viser.GuiButtonHandle
    status: viser.GuiMarkdownHandle
    replay_speed: viser.GuiButtonGroupHandle
    skip: viser.GuiButtonHandle
    keep: viser.GuiButtonHandle
    redo: viser.GuiButtonHandle
    again: viser.GuiButtonHandle
    help: viser.GuiButtonHandle

    def drawing_controls(self) -> tuple:
        return (self.undo, self.clear, self.replay, self.speed, self.hint, self.speed_now,
                self.legend)


def build_panel(gui: viser.GuiApi) -> DrawingPanel:
    keys = f"{min(SPEED_KEYS)}-{max(SPEED_KEYS)}"
    title = gui.add_markdown("")
    progress = gui.add_progress_bar(0.0)
    hint = gui.add_markdown(
        "Drag on the floor from the robot to the green cone. While you draw, hold "
        f"**{SPEED_DOWN_KEY}** (slower) or **{SPEED_UP_KEY}** (faster) to change the speed "
        f"by {SPEED_STEP:.2f} m/s steps; keys **{keys}** jump to "
        + ", ".join(f"{v:.2f}" for v in SPEED_KEYS.values()) + " m/s. The shaded band is "
        "the floor the robot's body covers.")
    speed_now = gui.add_markdown(speed_text(DEFAULT_SPEED))
    legend = gui.add_markdown(speed_legend())
    speed = gui.add_slider("Speed (m/s)", min=SPEED_MIN, max=SPEED_MAX, step=SPEED_STEP,
                           initial_value=DEFAULT_SPEED)
    view = gui.add_button_group("View", list(VIEWS.values()))
    turn_left = gui.add_button(TURN_LEFT, visible=False)
    turn_right = gui.add_button(TURN_RIGHT, visible=False)
    undo = gui.add_button("Undo last stroke", disabled=True)
    clear = gui.add_button("Clear path", color="red", disabled=True)
    replay = gui.add_button("Watch replay", color="blue", disabled=True)
    status = gui.add_markdown("")
    replay_speed = gui.add_button_group("Replay speed", list(REPLAY_SPEED_LABELS),
                                        visible=False)
    skip = gui.add_button("Skip to the end", visible=False)
    keep = gui.add_button("Keep", color="green", visible=False)
    redo = gui.add_button("Redo", color="red", visible=False)
    again = gui.add_button("Watch again", visible=False)
    help_ = gui.add_button("How it works", color="gray")
    return DrawingPanel(title, progress, hint, speed_now, legend, speed, view, turn_left,
                        turn_right, undo, clear, replay, status, replay_speed, skip, keep,
                        redo, again, help_)


def add_speed_commands(gui: viser.GuiApi, set_speed: Callable[[float], None],
                       current: Callable[[], float]) -> None:
    """The speed keys: 1-4 jump to a preset, Z/X step by SPEED_STEP (auto-repeating when
    held). async, like the drag callback, so a key pressed mid-drag applies from that point."""
    for key, value in SPEED_KEYS.items():
        command = gui.add_command(f"Speed {value:.2f} m/s", hotkey=key)

        async def preset(_: viser.CommandEvent, value: float = value) -> None:
            set_speed(value)

        command.on_trigger(preset)
    for key, steps, word in ((SPEED_DOWN_KEY, -1, "Slower"), (SPEED_UP_KEY, 1, "Faster")):
        command = gui.add_command(f"{word} by {SPEED_STEP:.2f} m/s", hotkey=key)

        async def fine(_: viser.CommandEvent, steps: int = steps) -> None:
            set_speed(step_speed(current(), steps))

        command.on_trigger(fine)
