"""The study's protocol: the plan of the demonstration session (seed paper, "User Study").

A participant works through the layouts in a fixed order and, in each, through every scenario
(the person's position–orientation pairs, 4 per layout) in the order of the layout file, keeping
3–5 demonstrations per scenario (the study sets the number). :func:`check_demos_per_scenario`
is the one check of that range; the API's field bounds and the database's check constraint use
its constants.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field

from sim.layout import LayoutError, get_layout

DEMO_LAYOUTS = ("corridor", "room")  # the order a participant works through the layouts
DEMOS_PER_SCENARIO_MIN, DEMOS_PER_SCENARIO_MAX = 3, 5  # kept demonstrations per scenario
DEMOS_PER_SCENARIO_DEFAULT = DEMOS_PER_SCENARIO_MIN

Step = tuple[str, int]  # (layout, scenario id)


class ProtocolError(ValueError):
    """A demonstration plan the study's protocol does not allow."""


def study_layouts(chosen: Iterable[str] | None) -> tuple[str, ...]:
    """The layouts a study's participants work through, in order: those of :data:`DEMO_LAYOUTS`
    the study chose, in that order, then any other chosen layout by name; none chosen (None
    or empty): every layout of :data:`DEMO_LAYOUTS`. The demonstration plan, its pair order,
    the progress and the evaluation all use this one order."""
    names = set(chosen or ())
    if not names:
        return DEMO_LAYOUTS
    return tuple(n for n in DEMO_LAYOUTS if n in names) + tuple(sorted(names - set(DEMO_LAYOUTS)))


def check_demos_per_scenario(n: object) -> int:
    """``n`` if it is an allowed number of kept demos per scenario, else :class:`ProtocolError`."""
    if isinstance(n, bool) or not isinstance(n, int) or not (
            DEMOS_PER_SCENARIO_MIN <= n <= DEMOS_PER_SCENARIO_MAX):
        raise ProtocolError(f"demos per scenario must be an integer from "
                            f"{DEMOS_PER_SCENARIO_MIN} to {DEMOS_PER_SCENARIO_MAX} (the "
                            f"paper's range), got {n!r}")
    return n


def demos_per_scenario_sql_check(column: str) -> str:
    """The database check-constraint expression of the same range, for ``column``."""
    return f"{column} BETWEEN {DEMOS_PER_SCENARIO_MIN} AND {DEMOS_PER_SCENARIO_MAX}"


@dataclass(frozen=True)
class DemonstrationPlan:
    """Which scenarios a participant demonstrates, in order, and how many kept demos each.

    Args:
        demos_per_scenario: kept demonstrations per scenario (3–5).
        layouts: layout names in the order they are worked through.

    Attributes:
        steps: every ``(layout, scenario)`` of the session, in order.
    """

    demos_per_scenario: int = DEMOS_PER_SCENARIO_DEFAULT
    layouts: tuple[str, ...] = DEMO_LAYOUTS
    steps: tuple[Step, ...] = field(init=False, repr=False)

    def __post_init__(self) -> None:
        check_demos_per_scenario(self.demos_per_scenario)
        if not self.layouts or len(set(self.layouts)) != len(self.layouts):
            raise ProtocolError(f"a plan needs one or more distinct layouts, got {self.layouts}")
        try:
            steps = tuple((name, s.id) for name in self.layouts
                          for s in get_layout(name).scenarios)
        except LayoutError as err:
            raise ProtocolError(str(err)) from None
        object.__setattr__(self, "steps", steps)

    def scenarios_in(self, layout: str) -> int:
        """How many scenarios ``layout`` has in this plan."""
        return sum(1 for name, _ in self.steps if name == layout)

    @property
    def demos_total(self) -> int:
        return self.demos_per_scenario * len(self.steps)

    def current(self, kept: Mapping[Step, int]) -> Step | None:
        """The first step with fewer kept demos than planned, or None when all are done."""
        return next((s for s in self.steps if kept.get(s, 0) < self.demos_per_scenario), None)

    def demos_done(self, kept: Mapping[Step, int]) -> int:
        """Kept demos that count towards the plan (extra ones of a step do not)."""
        return sum(min(kept.get(s, 0), self.demos_per_scenario) for s in self.steps)


# -- the evaluation session (the paper's second appointment) ----------------------------------
EVALUATION_LAYOUTS = DEMO_LAYOUTS  # the participant watches every layout they demonstrated


@dataclass(frozen=True)
class EvaluationStep:
    """One step of an evaluation session.

    ``kind`` is ``episode`` (watch one stored episode of ``condition`` in ``layout``'s
    ``scenario``), ``survey`` (the evaluation questionnaire about ``condition``) or ``final``
    (the personalisation-importance questionnaire).
    """

    kind: str
    condition: str | None = None
    layout: str | None = None
    scenario: int | None = None
    position: int | None = None  # 1, 2, 3: the condition's place in the participant's order


@dataclass(frozen=True)
class EvaluationPlan:
    """Every step of a participant's evaluation session, in order: for each condition of
    ``order``, its episode in every ``(layout, scenario)``, then its survey; at the end the
    personalisation-importance questionnaire. A session's progress is an index into
    :attr:`steps` (``len(steps)`` = finished), so a reload resumes exactly there.

    ``surveys`` / ``final``: whether the study asks the per-condition evaluation questionnaire
    and the closing personalisation-importance one (a study may choose neither).
    """

    order: tuple[str, ...]
    layouts: tuple[str, ...] = EVALUATION_LAYOUTS
    surveys: bool = True
    final: bool = True
    steps: tuple[EvaluationStep, ...] = field(init=False, repr=False)

    def __post_init__(self) -> None:
        if len(set(self.order)) != len(self.order) or not self.order:
            raise ProtocolError(f"an evaluation order names each condition once, got "
                                f"{self.order}")
        try:
            pairs = [(name, s.id) for name in self.layouts for s in get_layout(name).scenarios]
        except LayoutError as err:
            raise ProtocolError(str(err)) from None
        steps = []
        for pos, cond in enumerate(self.order, start=1):
            steps += [EvaluationStep("episode", cond, lay, sc, pos) for lay, sc in pairs]
            if self.surveys:
                steps.append(EvaluationStep("survey", cond, position=pos))
        if self.final:
            steps.append(EvaluationStep("final"))
        object.__setattr__(self, "steps", tuple(steps))

    @property
    def episodes(self) -> list[EvaluationStep]:
        """The episode steps (conditions x layouts x scenarios: 24 for the paper's study)."""
        return [s for s in self.steps if s.kind == "episode"]

    def episodes_per_condition(self) -> int:
        return len(self.episodes) // len(self.order)

    def episodes_of(self, condition: str) -> list[EvaluationStep]:
        return [s for s in self.episodes if s.condition == condition]

    def situation(self, step: EvaluationStep) -> tuple[int, int]:
        """``(k, n)``: episode ``step`` is situation k of the n its condition shows."""
        of = self.episodes_of(step.condition)
        return of.index(step) + 1, len(of)

    @property
    def asks_answers(self) -> bool:
        """Whether the session asks any questionnaire (what its thank-you may say)."""
        return self.surveys or self.final
