"""The real-robot run of a participant (seed paper, "Real-World Experiment"): marked done from
the dashboard by the experimenter who ran it, with the policy that drove the robot and who
entered the participant's real-robot answers on their behalf.

The run is also an ordinary ``real_robot`` :class:`~server.models.core.StudySession` (started and
ended at once: the dashboard records the run afterwards), so the session list, the grid and the
exports see it like every other session; the answers are ordinary survey rows of that session.
"""

from __future__ import annotations

from datetime import datetime

from sqlalchemy import ForeignKey, String
from sqlalchemy.orm import Mapped, mapped_column

from server.models.core import Base, utcnow


class RealRobotRun(Base):
    __tablename__ = "real_robot_run"
    id: Mapped[int] = mapped_column(primary_key=True)
    # (decision) one run per participant: the paper runs the own policy once in the room
    participant_id: Mapped[int] = mapped_column(
        ForeignKey("participant.id", ondelete="CASCADE"), unique=True)
    session_id: Mapped[int | None] = mapped_column(
        ForeignKey("study_session.id", ondelete="SET NULL"), default=None)
    policy_id: Mapped[int | None] = mapped_column(  # the policy that drove the robot
        ForeignKey("policy.id", ondelete="SET NULL"), default=None)
    marked_by: Mapped[str] = mapped_column(String(100))  # the experimenter's actor name
    marked_at: Mapped[datetime] = mapped_column(default=utcnow)
    answers_entered_by: Mapped[str | None] = mapped_column(String(100), default=None)
    answers_entered_at: Mapped[datetime | None] = mapped_column(default=None)


__all__ = ["RealRobotRun"]
