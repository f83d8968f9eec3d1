"""hardening: reserved revision slot

Revision ID: 0008
Revises: 0007
Create Date: 2026-12-16 19:20:00

A reserved place in the chain for the hardening work, so that work on several issues at once keeps
one linear history. It changes nothing until that work fills it; an unfilled slot is removed
before the work lands.
"""

from __future__ import annotations

revision = '0008'
down_revision = '0007'
branch_labels = None
depends_on = None


def upgrade() -> None:
    pass


def downgrade() -> None:
    pass
