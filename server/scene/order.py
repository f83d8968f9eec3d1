"""The order of a participant's demonstration pairs, from the study's design (issue 18 item 9).

``fixed``: the seed paper's protocol, the study's layouts (:func:`study.protocol.study_layouts`:
every layout of :data:`study.protocol.DEMO_LAYOUTS` unless the study chose some) and each
layout's pairs in the order of its file. ``counterbalanced``: over enrolment order, the
pairs of each layout follow the rows of a balanced Latin square (Williams design: every pair in
every position, and every pair directly before every other, equally often over a block of
rows), and the layouts' own order follows a balanced Latin square too, changing once a block
of pair orders is complete, so that a whole block crosses every layout order with every pair
order. A layout's pairs stay together: moving between the corridor and the room after every
pair would make the participant relearn the scene each time.

The order is drawn for the participant's enrolment rank
(:func:`server.services.evaluation.enrolment_rank`) and recorded
(:class:`server.models.scene_order.ParticipantSceneOrder`) when the scene first shows them a
pair; from then on the recorded order is the one followed.
"""

from __future__ import annotations

import math

from sqlalchemy import select
from sqlalchemy.exc import IntegrityError
from sqlalchemy.orm import Session

from server.models import Participant
from server.models.scene_order import (
    SCENE_ORDER_DEFAULT,
    ParticipantSceneOrder,
    StudySceneOrder,
)
from server.services.evaluation import enrolment_rank
from server.services.study_plan import chosen_layouts
from sim.layout import get_layout
from study.conditions import OrderDesign
from study.protocol import DEMO_LAYOUTS, Step


def balanced_latin_square(n: int) -> list[tuple[int, ...]]:
    """The rows of a Williams design for ``n`` items: ``n`` rows for even ``n``, ``2n`` for
    odd ``n`` (the square and its mirror). Each item holds each position, and directly follows
    each other item, equally often over all rows."""
    if n < 1:
        raise ValueError(f"a Latin square needs at least one item, got {n}")
    first, lo, hi = [0], 1, n - 1
    while len(first) < n:  # 0, 1, n-1, 2, n-2, ...
        first.append(lo)
        lo += 1
        if len(first) < n:
            first.append(hi)
            hi -= 1
    rows = [tuple((x + r) % n for x in first) for r in range(n)]
    if n % 2:
        rows += [tuple(reversed(row)) for row in rows]
    return rows


def pair_order(design: str, rank: int, layouts: tuple[str, ...] = DEMO_LAYOUTS
               ) -> tuple[Step, ...]:
    """Every (layout, scenario) pair in the order the participant of enrolment ``rank``
    (0 = the study's first) works through them under ``design``; ``layouts``: the study's, in
    order (the counterbalancing balances over these only)."""
    design = OrderDesign(design)
    if isinstance(rank, bool) or not isinstance(rank, int) or rank < 0:
        raise ValueError(f"the enrolment rank must be an integer >= 0, got {rank!r}")
    ids = {name: [s.id for s in get_layout(name).scenarios] for name in layouts}
    if design is OrderDesign.FIXED:
        return tuple((name, sid) for name in layouts for sid in ids[name])
    squares = {name: balanced_latin_square(len(ids[name])) for name in layouts}
    block = math.lcm(*(len(rows) for rows in squares.values()))
    layout_rows = balanced_latin_square(len(layouts))
    ordered = [layouts[i] for i in layout_rows[(rank // block) % len(layout_rows)]]
    return tuple((name, ids[name][i]) for name in ordered
                 for i in squares[name][rank % len(squares[name])])


def study_design(db: Session, study_id: int) -> str:
    """The study's pair-order design (:data:`SCENE_ORDER_DEFAULT` when none was chosen)."""
    row = db.scalar(select(StudySceneOrder).where(StudySceneOrder.study_id == study_id))
    return str(row.design if row is not None else SCENE_ORDER_DEFAULT)


def participant_order(db: Session, participant: Participant, *, record: bool = False
                      ) -> tuple[Step, ...]:
    """The participant's pair order: the recorded one, else drawn from the study's design
    (and recorded, committed, when ``record``: the scene is about to show the first pair)."""
    row = db.scalar(select(ParticipantSceneOrder).where(
        ParticipantSceneOrder.participant_id == participant.id))
    if row is not None:
        return tuple((str(lay), int(sid)) for lay, sid in row.steps)
    design, rank = study_design(db, participant.study_id), enrolment_rank(db, participant)
    steps = pair_order(design, rank, chosen_layouts(db, study_id=participant.study_id))
    if record:
        db.add(ParticipantSceneOrder(participant_id=participant.id, design=design, rank=rank,
                                     steps=[list(s) for s in steps]))
        try:
            db.commit()
        except IntegrityError:  # a second tab recorded it first: follow that one
            db.rollback()
            return participant_order(db, participant)
    return steps


def recorded_order(db: Session, participant_id: int) -> ParticipantSceneOrder | None:
    """The recorded order of a participant (None before the scene showed them a pair)."""
    return db.scalar(select(ParticipantSceneOrder).where(
        ParticipantSceneOrder.participant_id == participant_id))
