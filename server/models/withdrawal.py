"""The withdrawal record: what is needed to find and delete a withdrawn participant's rows again.

A restore from a backup taken before a withdrawal would bring the participant back;
``navstudy db restore`` re-applies every withdrawal recorded after the backup from these rows
(and from the journal file beside the database, see :mod:`server.services.backup`). The record
holds no personal data: the participant's row id (which names no one once its rows are gone),
its study's id, and a one-way hash of the pseudonymous code, so that an explicitly chosen code
is never given to a second person (an older export's ``Kestrel-42`` stays one person).
"""

from __future__ import annotations

from datetime import datetime

from sqlalchemy import Integer, String, UniqueConstraint
from sqlalchemy.orm import Mapped, mapped_column

from server.models.core import Base, utcnow


class Withdrawal(Base):
    __tablename__ = "withdrawal"
    id: Mapped[int] = mapped_column(primary_key=True)
    # no foreign key: the participant row is gone, and a restored older database must still
    # be able to match the id (ids are never reused, so it names only the withdrawn one)
    # not named participant_id: it is no participant's row (no table scan may take it for one)
    withdrawn_participant_id: Mapped[int] = mapped_column(Integer, unique=True)
    study_id: Mapped[int] = mapped_column(Integer, index=True)  # no FK either: outlives it
    code_hash: Mapped[str] = mapped_column(String(64))
    created_at: Mapped[datetime] = mapped_column(default=utcnow)

    __table_args__ = (UniqueConstraint("study_id", "code_hash", name="study_code_hash"),)


__all__ = ["Withdrawal"]
