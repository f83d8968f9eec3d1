"""participant scene order: the study's design and the order each participant was shown

Revision ID: 0011
Revises: 0010
Create Date: 2026-12-16 22:30:00

``study_scene_order``: a study's order design for the demonstration session's (layout,
scenario) pairs, ``fixed`` or ``counterbalanced``. Studies that exist already get no row, which
means ``fixed``: the order they had. ``participant_scene_order``: the order a participant was
shown, recorded when the scene first shows them a pair; it cascades with the participant.
"""

from __future__ import annotations

import sqlalchemy as sa

import server.models
from alembic import op

revision = '0011'
down_revision = '0010'
branch_labels = None
depends_on = None

DESIGNS = "design IN ('fixed', 'counterbalanced')"


def upgrade() -> None:
    op.create_table(
        'study_scene_order',
        sa.Column('id', sa.Integer(), nullable=False),
        sa.Column('study_id', sa.Integer(), nullable=False),
        sa.Column('design', sa.String(length=20), nullable=False),
        sa.CheckConstraint(DESIGNS, name=op.f('ck_study_scene_order_design')),
        sa.ForeignKeyConstraint(['study_id'], ['study.id'],
                                name=op.f('fk_study_scene_order_study_id_study'),
                                ondelete='CASCADE'),
        sa.PrimaryKeyConstraint('id', name=op.f('pk_study_scene_order')),
        sa.UniqueConstraint('study_id', name=op.f('uq_study_scene_order_study_id')),
        sqlite_autoincrement=True,
    )
    op.create_table(
        'participant_scene_order',
        sa.Column('id', sa.Integer(), nullable=False),
        sa.Column('participant_id', sa.Integer(), nullable=False),
        sa.Column('design', sa.String(length=20), nullable=False),
        sa.Column('rank', sa.Integer(), nullable=False),
        sa.Column('steps', sa.JSON(), nullable=False),
        sa.Column('created_at', server.models.UTCDateTime(), nullable=False),
        sa.CheckConstraint(DESIGNS, name=op.f('ck_participant_scene_order_design')),
        sa.ForeignKeyConstraint(['participant_id'], ['participant.id'],
                                name=op.f('fk_participant_scene_order_participant_id_participant'),
                                ondelete='CASCADE'),
        sa.PrimaryKeyConstraint('id', name=op.f('pk_participant_scene_order')),
        sa.UniqueConstraint('participant_id',
                            name=op.f('uq_participant_scene_order_participant_id')),
        sqlite_autoincrement=True,
    )


def downgrade() -> None:
    op.drop_table('participant_scene_order')
    op.drop_table('study_scene_order')
