"""hardening (issue 19): the withdrawal record

Revision ID: 0008
Revises: 0007
Create Date: 2026-12-16 19:20:00

Shared by two pieces of the hardening work; each keeps its operations in its own block below,
and ``upgrade``/``downgrade`` call every block.

- withdrawal (items 5 and 9): table ``withdrawal``, what is needed to find and delete a withdrawn
  participant's rows again after a restore, and to refuse their code to anyone else; no
  personal data (see ``server/models/withdrawal.py``).
"""

from __future__ import annotations

import sqlalchemy as sa

from alembic import op

revision = '0008'
down_revision = '0007'
branch_labels = None
depends_on = None


# -- block: withdrawal record (items 5 and 9) ---------------------------------------------
def _withdrawal_upgrade() -> None:
    op.create_table(
        'withdrawal',
        sa.Column('id', sa.Integer(), nullable=False),
        sa.Column('participant_id', sa.Integer(), nullable=False),
        sa.Column('study_id', sa.Integer(), nullable=False),
        sa.Column('code_hash', sa.String(length=64), nullable=False),
        sa.Column('created_at', sa.DateTime(timezone=True), nullable=False),
        sa.PrimaryKeyConstraint('id', name=op.f('pk_withdrawal')),
        sa.UniqueConstraint('participant_id', name=op.f('uq_withdrawal_participant_id')),
        sa.UniqueConstraint('study_id', 'code_hash', name='study_code_hash'),
        sqlite_autoincrement=True,
    )
    op.create_index(op.f('ix_withdrawal_study_id'), 'withdrawal', ['study_id'], unique=False)


def _withdrawal_downgrade() -> None:
    op.drop_index(op.f('ix_withdrawal_study_id'), table_name='withdrawal')
    op.drop_table('withdrawal')
# -- end block: withdrawal record -----------------------------------------------------------


def upgrade() -> None:
    _withdrawal_upgrade()


def downgrade() -> None:
    _withdrawal_downgrade()
