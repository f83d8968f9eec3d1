"""Who may see a study: its members (one or more owners, and members), plus admin accounts.

An admin (``Experimenter.is_admin``) creates accounts, assigns them to studies and sees every
study; any other experimenter sees only the studies they are a member of, in pages and REST
alike (:mod:`server.services.membership`). The dashboard's per-study options live here too.
"""

from __future__ import annotations

from datetime import datetime
from enum import StrEnum

from sqlalchemy import JSON, ForeignKey, String, Text, UniqueConstraint
from sqlalchemy.orm import Mapped, mapped_column

from server.models.core import Base, one_of, utcnow


class MemberRole(StrEnum):
    """An owner manages the study's members and may withdraw; a member runs the study."""

    OWNER = "owner"
    MEMBER = "member"


class StudyMember(Base):
    __tablename__ = "study_member"
    id: Mapped[int] = mapped_column(primary_key=True)
    study_id: Mapped[int] = mapped_column(ForeignKey("study.id", ondelete="CASCADE"), index=True)
    experimenter_id: Mapped[int] = mapped_column(
        ForeignKey("experimenter.id", ondelete="CASCADE"), index=True)
    role: Mapped[str] = mapped_column(String(20), default=MemberRole.MEMBER)
    created_at: Mapped[datetime] = mapped_column(default=utcnow)

    __table_args__ = (UniqueConstraint("study_id", "experimenter_id", name="study_experimenter"),
                      one_of("role", MemberRole, name="role"))


class StudyOption(Base):
    """A study's dashboard options (one row per study; a missing row means the defaults)."""

    __tablename__ = "study_option"
    id: Mapped[int] = mapped_column(primary_key=True)
    study_id: Mapped[int] = mapped_column(ForeignKey("study.id", ondelete="CASCADE"),
                                          unique=True)
    # start a layout's training as soon as a participant's kept demos for it are complete
    auto_train: Mapped[bool] = mapped_column(default=True)
    layouts: Mapped[list[str] | None] = mapped_column(JSON, default=None)  # None: every layout
    consent_text: Mapped[str] = mapped_column(Text, default="")
    questionnaires: Mapped[list[str] | None] = mapped_column(JSON, default=None)  # None: all


__all__ = ["MemberRole", "StudyMember", "StudyOption"]
