"""participant scene order (reserved slot, filled by the scene work)

Revision ID: 0011
Revises: 0010
Create Date: 2026-12-16 22:30:00

Nothing yet: this revision keeps the chain linear while parallel work fills it.
"""

from __future__ import annotations

revision = '0011'
down_revision = '0010'
branch_labels = None
depends_on = None


def upgrade() -> None:
    pass


def downgrade() -> None:
    pass
