"""A participant's progress through the demonstration session, computed from the database.

Never from per-client memory: a reload is a new viser client, and the kept demonstrations in
the database are the only truth about what is done. What has to be done is the study's
:class:`~study.protocol.DemonstrationPlan`, in the participant's pair order
(:mod:`server.scene.order`), and the closing questionnaire if the study asks it.
"""

from __future__ import annotations

from dataclasses import dataclass

from sqlalchemy.orm import Session

from server.models import Participant
from server.scene.order import participant_order
from server.services import demos, studies, study_plan, surveys
from study.protocol import DemonstrationPlan, Step
from study.questionnaires import DEMO_INTERFACE


@dataclass(frozen=True)
class DemoProgress:
    """Kept demos per (layout, scenario) step of the plan, in the participant's order, and
    whether the closing questionnaire is answered (or not asked by the study)."""

    plan: DemonstrationPlan
    kept: dict[Step, int]
    questionnaire_done: bool
    order: tuple[Step, ...] = ()  # the pairs in the order shown; empty: the plan's order
    ask_questionnaire: bool = True  # the study chose the demo_interface questionnaire

    @property
    def steps(self) -> tuple[Step, ...]:
        return self.order or self.plan.steps

    @property
    def current(self) -> Step | None:
        """The first step that still needs demonstrations, or None when all are done."""
        n = self.plan.demos_per_scenario
        return next((s for s in self.steps if self.kept.get(s, 0) < n), None)

    @property
    def demos_done(self) -> int:
        return self.plan.demos_done(self.kept)

    @property
    def demos_total(self) -> int:
        return self.plan.demos_total

    @property
    def percent(self) -> float:
        return 100.0 * self.demos_done / self.demos_total

    @property
    def finished(self) -> bool:
        return self.current is None and self.questionnaire_done

    def label(self) -> str:
        """``"corridor, pair 2 of 4, demo 1 of 3"`` for the current step (a participant reads
        "pair": the person's position and orientation; its number is its place in the order
        this participant is shown the layout's pairs)."""
        cur = self.current
        if cur is None:
            return "all demonstrations done"
        layout, _ = cur
        of_layout = [s for s in self.steps if s[0] == layout]
        demo = self.kept.get(cur, 0) + 1
        return (f"{layout}, pair {of_layout.index(cur) + 1} of {len(of_layout)}, "
                f"demo {demo} of {self.plan.demos_per_scenario}")


def load_demo_progress(db: Session, participant: Participant, *, record: bool = False
                       ) -> DemoProgress:
    """Progress of ``participant`` from their kept demos and survey answers; ``record``: also
    record their pair order now if it is not yet (the scene is about to show a pair)."""
    study = studies.get_study(db, participant.study_id)
    kept: dict[Step, int] = {}
    for d in demos.list_demos(db, participant_id=participant.id, kept=True):
        kept[(d.layout, d.scenario)] = kept.get((d.layout, d.scenario), 0) + 1
    ask = study_plan.asks(db, study_id=study.id, questionnaire=DEMO_INTERFACE.id)
    answered = not ask or any(r["participant"] == participant.code
                              and r["questionnaire"] == DEMO_INTERFACE.id
                              for r in surveys.answers_of_study(db, study.id))
    plan = DemonstrationPlan(study.demos_per_scenario,
                             study_plan.chosen_layouts(db, study_id=study.id))
    order = participant_order(db, participant, record=record)
    if set(order) != set(plan.steps):  # a layout file changed its pairs since: the plan's order
        order = plan.steps
    return DemoProgress(plan, kept, answered, order, ask)
