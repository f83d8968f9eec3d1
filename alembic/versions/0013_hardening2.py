"""hardening (reserved slot)

Revision ID: 0013
Revises: 0012
Create Date: 2026-12-16 22:30:00

Nothing yet: this revision keeps the chain linear while parallel work fills it.
"""

from __future__ import annotations

revision = '0013'
down_revision = '0012'
branch_labels = None
depends_on = None


def upgrade() -> None:
    pass


def downgrade() -> None:
    pass
