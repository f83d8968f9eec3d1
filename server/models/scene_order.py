"""The order of the demonstration session's (layout, scenario) pairs: the study's design and
the order each participant was shown (seed paper, "User Study"; issue 18 item 9).

- :class:`StudySceneOrder`: one row per study with its design, ``fixed`` or ``counterbalanced``
  (the same two designs as the evaluation's condition order, :class:`study.conditions.
  OrderDesign`). A study without a row has :data:`SCENE_ORDER_DEFAULT`.
- :class:`ParticipantSceneOrder`: the order a participant works through, recorded when the
  scene first shows them a pair and followed from then on (a later change of the study's design
  does not reshuffle a participant half-way). Withdrawal deletes it with the participant.
"""

from __future__ import annotations

from datetime import datetime

from sqlalchemy import JSON, ForeignKey, Integer, String
from sqlalchemy.orm import Mapped, backref, mapped_column, relationship

from server.models.core import Base, Study, one_of, utcnow
from study.conditions import OrderDesign

# (decision) fixed: the seed paper's protocol (layouts and pairs in the layout files' order),
# and the order every study had before a study could choose. The demonstrations' order is not
# compared between conditions (the evaluation's order is, hence its counterbalanced default);
# a study that wants practice effects spread over the pairs chooses counterbalanced.
SCENE_ORDER_DEFAULT = OrderDesign.FIXED


class StudySceneOrder(Base):
    __tablename__ = "study_scene_order"
    id: Mapped[int] = mapped_column(primary_key=True)
    study_id: Mapped[int] = mapped_column(ForeignKey("study.id", ondelete="CASCADE"),
                                          unique=True)
    design: Mapped[str] = mapped_column(String(20), default=SCENE_ORDER_DEFAULT)
    # ``study.scene_order_row`` (None: the default), read by the REST StudyPublic; declared
    # from here, so the core models need not know the scene's tables
    study: Mapped[Study] = relationship(backref=backref(
        "scene_order_row", uselist=False, lazy="selectin", passive_deletes=True))

    __table_args__ = (one_of("design", OrderDesign, name="design"),)


class ParticipantSceneOrder(Base):
    __tablename__ = "participant_scene_order"
    id: Mapped[int] = mapped_column(primary_key=True)
    participant_id: Mapped[int] = mapped_column(
        ForeignKey("participant.id", ondelete="CASCADE"), unique=True)
    design: Mapped[str] = mapped_column(String(20))  # the study's design when recorded
    rank: Mapped[int] = mapped_column(Integer)  # enrolment rank the order was drawn for
    steps: Mapped[list] = mapped_column(JSON)  # [[layout, scenario id], ...] in the order shown
    created_at: Mapped[datetime] = mapped_column(default=utcnow)

    __table_args__ = (one_of("design", OrderDesign, name="design"),)


__all__ = ["SCENE_ORDER_DEFAULT", "ParticipantSceneOrder", "StudySceneOrder"]
