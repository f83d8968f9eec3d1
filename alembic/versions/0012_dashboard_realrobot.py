"""dashboard real-robot record (reserved slot)

Revision ID: 0012
Revises: 0011
Create Date: 2026-12-16 22:30:00

Nothing yet: this revision keeps the chain linear while parallel work fills it.
"""

from __future__ import annotations

revision = '0012'
down_revision = '0011'
branch_labels = None
depends_on = None


def upgrade() -> None:
    pass


def downgrade() -> None:
    pass
