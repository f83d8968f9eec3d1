"""The screens around the drawing: session code, consent, instructions, questionnaire, messages.

Each is a viser modal of one client (modals cannot be dismissed by the participant; they close
when the flow moves on). Callbacks receive plain values, never viser events.
"""

from __future__ import annotations

from collections.abc import Callable

import viser
from viser._gui_handles import GuiModalHandle  # not re-exported by viser 1.1.1

from demos.processing import GOAL_TOLERANCE
from server.scene.scene_math import SPEED_DOWN_KEY, SPEED_KEYS, SPEED_STEP, SPEED_UP_KEY
from study.protocol import DEMO_LAYOUTS, DemonstrationPlan
from study.questionnaires import LIKERT, Questionnaire

_SLOW, _FAST = min(SPEED_KEYS, key=SPEED_KEYS.get), max(SPEED_KEYS, key=SPEED_KEYS.get)

def consent_text(layouts: tuple[str, ...] = DEMO_LAYOUTS, *, questions: bool = True) -> str:
    """The default consent text (a study without its own), true to the study's plan: the
    layouts it demonstrates in, its number of situations, and the closing questions only
    where the study asks them."""
    where = " and of ".join(f"a {name}" for name in layouts)
    situations = len(DemonstrationPlan(layouts=layouts).steps)
    ask = " and answer three short questions at the end" if questions else ""
    stored = "drawings and answers" if questions else "drawings"
    return f"""\
**How should a robot move around people?** In this study you show a robot how it should drive
past a person, by drawing its path and speed on the floor of {where}.

- It takes about 20-30 minutes. You will draw a few paths for each of
  {situations} situations{ask}.
- We store your {stored} under a pseudonymous participant code, never your name.
  They are used to train a robot navigation policy and for scientific publications.
- Taking part is voluntary. You can stop at any time and ask the experimenter to delete all
  your data (withdrawal), without giving a reason.

Do you agree to take part?"""


CONSENT_TEXT = consent_text()  # the seed paper's plan: corridor and room, closing questions

INSTRUCTIONS_TEXT = f"""\
You will see a **robot** (dark disc, white mark at its front), a **person** (coloured figure,
the arrow and nose show where they look) and a **green cone**, the robot's goal.

1. **Drag on the floor** from the robot to the green cone to draw the path the robot should
   take; end it at the cone (within {GOAL_TOLERANCE:.1f} m). You can draw in several strokes;
   *Undo last stroke* removes the last one. A click on the floor adds a single waypoint. The
   shaded band around the line is the floor the robot's body will cover.
2. **Speed**: while drawing, hold **{SPEED_DOWN_KEY}** (slower) or **{SPEED_UP_KEY}** (faster):
   each step is {SPEED_STEP:.2f} m/s. Keys **{_SLOW}**-**{_FAST}** jump to fixed speeds
   ({_SLOW} = {SPEED_KEYS[_SLOW]:.2f} m/s, slow ... {_FAST} = {SPEED_KEYS[_FAST]:.2f} m/s, fast).
   The slider sets the speed between strokes. The path is coloured by speed: blue slow, red
   fast (legend in the panel).
3. Press **Watch replay** to see the robot drive your path (2× and 4× speed it up, *Skip to
   the end* jumps there), then **Keep** it or **Redo** it. If a path cannot be used, the panel
   says why and red numbered rings mark the spots.

Change the camera with *Overview*, *Top-down* and *Human's eye view* (there, turn the head
left and right), or drag outside the floor to turn it. *How it works* reopens this text."""


def panel_note(client: viser.ClientHandle, text: str) -> viser.GuiMarkdownHandle:
    """A line in the side panel; with an empty panel viser shows its own settings there."""
    return client.gui.add_markdown(text)


def message(client: viser.ClientHandle, title: str, text: str) -> GuiModalHandle:
    """A modal with only a text (invalid link, thank-you, declined consent); the panel is
    cleared, so nothing else remains on the screen."""
    client.gui.reset()
    panel_note(client, "**Robot navigation study**")  # the title once, in the modal
    modal = client.gui.add_modal(title)
    with modal:
        client.gui.add_markdown(text)
    return modal


def session_code(client: viser.ClientHandle, on_code: Callable[[str], None],
                 error: str | None = None) -> GuiModalHandle:
    """The page was opened without a personal link: point to the invite link first; the long
    code in it can still be pasted (never typed: it has 43 characters)."""
    modal = client.gui.add_modal("Please open your invite link")
    with modal:
        client.gui.add_markdown(
            (f"**{error}**\n\n" if error else "")
            + "This page needs your **personal invite link**: open the link from your "
            "invitation (e-mail or the experimenter's sheet), or ask the experimenter to open "
            "it for you on this device.\n\nIf you were given the link's code instead, paste "
            "it here:")
        code = client.gui.add_text("Session code", initial_value="")
        go = client.gui.add_button("Continue")

    @go.on_click
    def _(_: viser.GuiEvent) -> None:
        modal.close()
        on_code(code.value.strip())

    return modal


def consent(client: viser.ClientHandle, on_agree: Callable[[], None],
            on_decline: Callable[[], None], *, text: str = "",
            default: str = CONSENT_TEXT) -> GuiModalHandle:
    """The consent screen: the study's own ``text`` (set on the dashboard) when it has one,
    else ``default`` (:func:`consent_text` of the study's plan); the buttons are the same
    either way."""
    modal = client.gui.add_modal("Consent")
    with modal:
        client.gui.add_markdown(text.strip() or default)
        agree = client.gui.add_button("I agree", color="green")
        decline = client.gui.add_button("I do not agree", color="gray")

    @agree.on_click
    def _(_: viser.GuiEvent) -> None:
        modal.close()
        on_agree()

    @decline.on_click
    def _(_: viser.GuiEvent) -> None:
        modal.close()
        on_decline()

    return modal


def instructions(client: viser.ClientHandle, on_start: Callable[[], None], *,
                 button: str = "Start") -> GuiModalHandle:
    """The instructions; also reopened from the drawing panel (then ``button`` says so)."""
    modal = client.gui.add_modal("How it works")
    with modal:
        client.gui.add_markdown(INSTRUCTIONS_TEXT)
        start = client.gui.add_button(button)

    @start.on_click
    def _(_: viser.GuiEvent) -> None:
        modal.close()
        on_start()

    return modal


def likert_labels(anchors: tuple[str, ...]) -> list[str]:
    """The button labels of one Likert item: the score and its anchor word."""
    return [f"{v} {a}" for v, a in zip(LIKERT, anchors, strict=True)]


def questionnaire(client: viser.ClientHandle, q: Questionnaire,
                  on_submit: Callable[[dict[str, int]], str | None]) -> GuiModalHandle:
    """Likert items as button groups 1-5 with their anchor words; ``on_submit`` returns an
    error text or None."""
    modal = client.gui.add_modal(q.title)
    answers: dict[str, int] = {}
    with modal:
        client.gui.add_markdown("How much do you agree? Each button says what it means.")
        shown: dict[str, viser.GuiMarkdownHandle] = {}
        for n, item in enumerate(q.items, start=1):
            client.gui.add_markdown(f"**{n}. {item.text}**")
            # the anchor words on the buttons ("1 strongly disagree" ... "5 strongly agree"):
            # a number alone makes the participant guess which end is which
            options = likert_labels(item.anchors)
            group = client.gui.add_button_group(f"Q{n}", options)
            shown[item.id] = client.gui.add_markdown("*not answered yet*")

            def pick(event: viser.GuiEvent, item_id: str = item.id,
                     options: list[str] = options) -> None:
                score = LIKERT[options.index(event.target.value)]
                answers[item_id] = score
                anchor = q.item(item_id).anchors[score - 1]
                shown[item_id].content = f"Your answer: **{score}** ({anchor})"
                submit.disabled = len(answers) < len(q.items)

            group.on_click(pick)
        status = client.gui.add_markdown("")
        submit = client.gui.add_button("Submit answers", disabled=True)

    @submit.on_click
    def _(_: viser.GuiEvent) -> None:
        submit.disabled = True
        error = on_submit(dict(answers))
        if error is None:
            if not modal.closed:  # the thank-you screen may have cleared it already
                modal.close()
        else:
            status.content = f"**Not saved:** {error}"
            submit.disabled = False

    return modal
