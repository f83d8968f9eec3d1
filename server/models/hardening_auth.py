"""Login throttling, per-study invite lifetimes and the readiness write probe.

Failed logins are counted per key: a username or a client address, each stored only as its
SHA-256, so the table holds no address and no guessed name in the clear.
"""

from __future__ import annotations

from datetime import datetime

from sqlalchemy import Float, ForeignKey, String
from sqlalchemy.orm import Mapped, mapped_column

from server.models.core import Base, utcnow


class LoginFailure(Base):
    """One failed login, under the hash of its username or of its client (two rows each)."""

    __tablename__ = "login_failure"
    id: Mapped[int] = mapped_column(primary_key=True)
    key_hash: Mapped[str] = mapped_column(String(64), index=True)
    at: Mapped[datetime] = mapped_column(default=utcnow)


class InviteLifetime(Base):
    """How long a study's invite links live, from the participant's creation (days)."""

    __tablename__ = "invite_lifetime"
    id: Mapped[int] = mapped_column(primary_key=True)
    study_id: Mapped[int] = mapped_column(ForeignKey("study.id", ondelete="CASCADE"),
                                          unique=True)
    days: Mapped[float] = mapped_column(Float)


class HealthProbe(Base):
    """One row that readiness rewrites, to prove the database takes writes."""

    __tablename__ = "health_probe"
    id: Mapped[int] = mapped_column(primary_key=True)
    checked_at: Mapped[datetime] = mapped_column(default=utcnow)


__all__ = ["HealthProbe", "InviteLifetime", "LoginFailure"]
