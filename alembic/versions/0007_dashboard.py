"""dashboard: study members, admin accounts, a study's dashboard options

Revision ID: 0007
Revises: 0006
Create Date: 2026-12-16 19:20:00

``study_member`` (owner/member of a study), ``study_option`` (auto-start training, on by
default; the layouts, consent text and questionnaires the study uses) and ``experimenter.is_admin``. Before this revision every account saw every study, so
an upgrade keeps that access explicit instead of taking it away silently: every existing account
becomes a member of every existing study, the account that created a study (its audit event) its
owner, and the oldest account an admin, who can then narrow the membership in the dashboard.
"""

from __future__ import annotations

import sqlalchemy as sa

from alembic import op

revision = '0007'
down_revision = '0006'
branch_labels = None
depends_on = None


def upgrade() -> None:
    op.create_table(
        'study_member',
        sa.Column('id', sa.Integer(), nullable=False),
        sa.Column('study_id', sa.Integer(), nullable=False),
        sa.Column('experimenter_id', sa.Integer(), nullable=False),
        sa.Column('role', sa.String(length=20), nullable=False),
        sa.Column('created_at', sa.DateTime(timezone=True), nullable=False),
        sa.CheckConstraint("role IN ('owner', 'member')", name=op.f('ck_study_member_role')),
        sa.ForeignKeyConstraint(['experimenter_id'], ['experimenter.id'],
                                name=op.f('fk_study_member_experimenter_id_experimenter'),
                                ondelete='CASCADE'),
        sa.ForeignKeyConstraint(['study_id'], ['study.id'],
                                name=op.f('fk_study_member_study_id_study'), ondelete='CASCADE'),
        sa.PrimaryKeyConstraint('id', name=op.f('pk_study_member')),
        sa.UniqueConstraint('study_id', 'experimenter_id',
                            name='study_experimenter'),
        sqlite_autoincrement=True)
    op.create_index(op.f('ix_study_member_study_id'), 'study_member', ['study_id'])
    op.create_index(op.f('ix_study_member_experimenter_id'), 'study_member', ['experimenter_id'])
    op.create_table(
        'study_option',
        sa.Column('id', sa.Integer(), nullable=False),
        sa.Column('study_id', sa.Integer(), nullable=False),
        sa.Column('auto_train', sa.Boolean(), nullable=False),
        sa.Column('layouts', sa.JSON(), nullable=True),
        sa.Column('consent_text', sa.Text(), nullable=False),
        sa.Column('questionnaires', sa.JSON(), nullable=True),
        sa.ForeignKeyConstraint(['study_id'], ['study.id'],
                                name=op.f('fk_study_option_study_id_study'), ondelete='CASCADE'),
        sa.PrimaryKeyConstraint('id', name=op.f('pk_study_option')),
        sa.UniqueConstraint('study_id', name=op.f('uq_study_option_study_id')),
        sqlite_autoincrement=True)
    with op.batch_alter_table('experimenter',
                              table_kwargs={"sqlite_autoincrement": True}) as batch_op:
        batch_op.add_column(sa.Column('is_admin', sa.Boolean(), nullable=False,
                                      server_default=sa.false()))
    with op.batch_alter_table('experimenter',
                              table_kwargs={"sqlite_autoincrement": True}) as batch_op:
        batch_op.alter_column('is_admin', server_default=None)
    bind = op.get_bind()
    accounts = [r[0] for r in bind.execute(sa.text("SELECT id FROM experimenter ORDER BY id"))]
    if not accounts:
        return
    bind.execute(sa.text("UPDATE experimenter SET is_admin = :t WHERE id = :i"),
                 {"t": True, "i": accounts[0]})
    creators = {}
    for actor, study_id in bind.execute(sa.text(
            "SELECT actor, record_id FROM audit_event WHERE action = 'study.create'")):
        if actor.startswith("experimenter:") and actor[13:].isdigit():
            creators[study_id] = int(actor[13:])
    for (study_id,) in bind.execute(sa.text("SELECT id FROM study")).fetchall():
        for exp in accounts:
            bind.execute(sa.text(
                "INSERT INTO study_member (study_id, experimenter_id, role, created_at) "
                "VALUES (:s, :e, :r, CURRENT_TIMESTAMP)"),
                {"s": study_id, "e": exp,
                 "r": "owner" if creators.get(study_id) == exp else "member"})


def downgrade() -> None:
    with op.batch_alter_table('experimenter',
                              table_kwargs={"sqlite_autoincrement": True}) as batch_op:
        batch_op.drop_column('is_admin')
    op.drop_table('study_option')
    op.drop_index(op.f('ix_study_member_experimenter_id'), table_name='study_member')
    op.drop_index(op.f('ix_study_member_study_id'), table_name='study_member')
    op.drop_table('study_member')
