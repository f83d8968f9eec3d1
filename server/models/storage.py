"""Files of training jobs kept in the database: checkpoints and the finished policy's files.

A worker needs nothing but the database URL and the Redis URL (no shared filesystem): it writes a
job's run directory in its own data dir as scratch, and stores each checkpoint and, when done,
the policy's files here, so any other worker can resume the job and the API can serve the
policy. A row belongs to its job and its participant (both cascade), so withdrawal deletes it.
"""

from __future__ import annotations

from datetime import datetime

from sqlalchemy import ForeignKey, Integer, LargeBinary, String, UniqueConstraint
from sqlalchemy.orm import Mapped, mapped_column

from server.models.core import Base, utcnow


class StoredFile(Base):
    """One file of a job's run directory (``trainer.rundir.RunFile``), its bytes and hash."""

    __tablename__ = "stored_file"
    id: Mapped[int] = mapped_column(primary_key=True)
    participant_id: Mapped[int] = mapped_column(
        ForeignKey("participant.id", ondelete="CASCADE"), index=True)
    job_id: Mapped[int] = mapped_column(ForeignKey("training_job.id", ondelete="CASCADE"))
    name: Mapped[str] = mapped_column(String(100))  # the file's name in the run directory
    size: Mapped[int] = mapped_column(Integer)
    sha256: Mapped[str] = mapped_column(String(64))
    # deferred: listing a job's files never loads a checkpoint's (up to ~130 MB) bytes
    data: Mapped[bytes] = mapped_column(LargeBinary, deferred=True)
    updated_at: Mapped[datetime] = mapped_column(default=utcnow)

    __table_args__ = (UniqueConstraint("job_id", "name", name="job_file"),)
