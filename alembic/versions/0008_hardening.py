"""hardening (issue 19): the withdrawal record

Revision ID: 0008
Revises: 0007
Create Date: 2026-12-16 19:20:00

Shared by two pieces of the hardening work; each keeps its operations in its own block below,
and ``upgrade``/``downgrade`` call every block.

- withdrawal (items 5 and 9): table ``withdrawal``, what is needed to find and delete a withdrawn
  participant's rows again after a restore, and to refuse their code to anyone else; no
  personal data (see ``server/models/withdrawal.py``).
- auth and health (items 3, 6 and 8): ``login_failure`` (failed logins under the SHA-256 of
  their username or client, for throttling), ``invite_lifetime`` (a study's invite lifetime in
  days), ``health_probe`` (the row readiness rewrites); see ``server/models/hardening_auth.py``.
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
        sa.Column('withdrawn_participant_id', sa.Integer(), nullable=False),
        sa.Column('study_id', sa.Integer(), nullable=False),
        sa.Column('code_hash', sa.String(length=64), nullable=False),
        sa.Column('created_at', sa.DateTime(timezone=True), nullable=False),
        sa.PrimaryKeyConstraint('id', name=op.f('pk_withdrawal')),
        sa.UniqueConstraint('withdrawn_participant_id',
                            name=op.f('uq_withdrawal_withdrawn_participant_id')),
        sa.UniqueConstraint('study_id', 'code_hash', name='study_code_hash'),
        sqlite_autoincrement=True,
    )
    op.create_index(op.f('ix_withdrawal_study_id'), 'withdrawal', ['study_id'], unique=False)


def _withdrawal_downgrade() -> None:
    op.drop_index(op.f('ix_withdrawal_study_id'), table_name='withdrawal')
    op.drop_table('withdrawal')
# -- end block: withdrawal record -----------------------------------------------------------


# -- block: auth and health (items 3, 6 and 8) ----------------------------------------------
def _auth_upgrade() -> None:
    op.create_table(
        'login_failure',
        sa.Column('id', sa.Integer(), nullable=False),
        sa.Column('key_hash', sa.String(length=64), nullable=False),
        sa.Column('at', sa.DateTime(timezone=True), nullable=False),
        sa.PrimaryKeyConstraint('id', name=op.f('pk_login_failure')),
        sqlite_autoincrement=True,
    )
    op.create_index(op.f('ix_login_failure_key_hash'), 'login_failure', ['key_hash'],
                    unique=False)
    op.create_table(
        'invite_lifetime',
        sa.Column('id', sa.Integer(), nullable=False),
        sa.Column('study_id', sa.Integer(), nullable=False),
        sa.Column('days', sa.Float(), nullable=False),
        sa.ForeignKeyConstraint(['study_id'], ['study.id'], ondelete='CASCADE',
                                name=op.f('fk_invite_lifetime_study_id_study')),
        sa.PrimaryKeyConstraint('id', name=op.f('pk_invite_lifetime')),
        sa.UniqueConstraint('study_id', name=op.f('uq_invite_lifetime_study_id')),
        sqlite_autoincrement=True,
    )
    op.create_table(
        'health_probe',
        sa.Column('id', sa.Integer(), nullable=False),
        sa.Column('checked_at', sa.DateTime(timezone=True), nullable=False),
        sa.PrimaryKeyConstraint('id', name=op.f('pk_health_probe')),
        sqlite_autoincrement=True,
    )


def _auth_downgrade() -> None:
    op.drop_table('health_probe')
    op.drop_table('invite_lifetime')
    op.drop_index(op.f('ix_login_failure_key_hash'), table_name='login_failure')
    op.drop_table('login_failure')
# -- end block: auth and health -------------------------------------------------------------


def upgrade() -> None:
    _withdrawal_upgrade()
    _auth_upgrade()


def downgrade() -> None:
    _auth_downgrade()
    _withdrawal_downgrade()
