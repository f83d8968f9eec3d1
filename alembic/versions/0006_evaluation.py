"""evaluation: the study's condition order, prepared evaluations, their episodes and ratings

Revision ID: 0006
Revises: 0005
Create Date: 2026-12-16 19:20:00

``study.condition_order``: ``fixed`` (the seed paper's SC -> DWA -> Ours) or ``counterbalanced``.
A new study gets ``counterbalanced`` (the model's default); studies that exist already get it
too, through a server default that is dropped again. The tables of :mod:`server.models.evaluation`:
``evaluation`` (one per participant: order, labels, approved policies, status, progress),
``evaluation_episode`` (stored episodes with provenance), ``evaluation_rating`` and
``evaluation_rating_response`` (what each rating needs beside its answers) and
``evaluation_view`` (every episode shown). Value lists are written out as of this revision.
"""

from __future__ import annotations

import sqlalchemy as sa

from alembic import op
from server.models.core import UTCDateTime

revision = '0006'
down_revision = '0005'
branch_labels = None
depends_on = None

CONDITION = "condition IS NULL OR condition IN ('own_policy', 'dwa', 'social_cost')"
AUTO = {"sqlite_autoincrement": True}


def _pk(table: str) -> sa.PrimaryKeyConstraint:
    return sa.PrimaryKeyConstraint('id', name=op.f(f'pk_{table}'))


def _fk(table: str, column: str, target: str, ondelete: str) -> sa.ForeignKeyConstraint:
    return sa.ForeignKeyConstraint([column], [f'{target}.id'], ondelete=ondelete,
                                   name=op.f(f'fk_{table}_{column}_{target}'))


def upgrade() -> None:
    with op.batch_alter_table('study', table_kwargs=AUTO) as batch_op:
        batch_op.add_column(sa.Column('condition_order', sa.String(length=20), nullable=False,
                                      server_default='counterbalanced'))
    with op.batch_alter_table('study', table_kwargs=AUTO) as batch_op:
        batch_op.alter_column('condition_order', server_default=None)
        batch_op.create_check_constraint(
            op.f('ck_study_condition_order'),
            "condition_order IN ('fixed', 'counterbalanced')")

    op.create_table(
        'evaluation',
        sa.Column('id', sa.Integer(), nullable=False),
        sa.Column('participant_id', sa.Integer(), nullable=False),
        sa.Column('design', sa.String(length=20), nullable=False),
        sa.Column('rank', sa.Integer(), nullable=False),
        sa.Column('order', sa.JSON(), nullable=False),
        sa.Column('labels', sa.JSON(), nullable=False),
        sa.Column('policy_ids', sa.JSON(), nullable=False),
        sa.Column('playback_speed', sa.Float(), nullable=False),
        sa.Column('status', sa.String(length=20), nullable=False),
        sa.Column('error', sa.Text(), nullable=True),
        sa.Column('cursor', sa.Integer(), nullable=False),
        sa.Column('session_id', sa.Integer(), nullable=True),
        sa.Column('prepared_by', sa.String(length=100), nullable=False),
        sa.Column('prepared_at', UTCDateTime(), nullable=False),
        sa.Column('computed_at', UTCDateTime(), nullable=True),
        sa.Column('opened_at', UTCDateTime(), nullable=True),
        sa.Column('finished_at', UTCDateTime(), nullable=True),
        sa.CheckConstraint("status IN ('computing', 'ready', 'failed')",
                           name=op.f('ck_evaluation_status')),
        sa.CheckConstraint("design IN ('fixed', 'counterbalanced')",
                           name=op.f('ck_evaluation_design')),
        sa.CheckConstraint('playback_speed > 0', name=op.f('ck_evaluation_playback_speed')),
        _fk('evaluation', 'participant_id', 'participant', 'CASCADE'),
        _fk('evaluation', 'session_id', 'study_session', 'SET NULL'),
        _pk('evaluation'),
        sa.UniqueConstraint('participant_id', name=op.f('uq_evaluation_participant_id')),
        **AUTO)

    op.create_table(
        'evaluation_episode',
        sa.Column('id', sa.Integer(), nullable=False),
        sa.Column('evaluation_id', sa.Integer(), nullable=False),
        sa.Column('condition', sa.String(length=50), nullable=False),
        sa.Column('layout', sa.String(length=50), nullable=False),
        sa.Column('scenario', sa.Integer(), nullable=False),
        sa.Column('controller', sa.JSON(), nullable=False),
        sa.Column('layout_hash', sa.String(length=64), nullable=False),
        sa.Column('seed', sa.Integer(), nullable=False),
        sa.Column('start', sa.JSON(), nullable=False),
        sa.Column('goal', sa.JSON(), nullable=False),
        sa.Column('human', sa.JSON(), nullable=False),
        sa.Column('outcome', sa.String(length=20), nullable=False),
        sa.Column('steps', sa.Integer(), nullable=False),
        sa.Column('trajectory', sa.JSON(), nullable=False),
        sa.Column('metrics', sa.JSON(), nullable=False),
        sa.Column('created_at', UTCDateTime(), nullable=False),
        sa.CheckConstraint(f"condition IS NOT NULL AND ({CONDITION})",
                           name=op.f('ck_evaluation_episode_condition')),
        _fk('evaluation_episode', 'evaluation_id', 'evaluation', 'CASCADE'),
        _pk('evaluation_episode'),
        sa.UniqueConstraint('evaluation_id', 'condition', 'layout', 'scenario',
                            name='evaluation_episode_key'),
        **AUTO)
    op.create_index(op.f('ix_evaluation_episode_evaluation_id'), 'evaluation_episode',
                    ['evaluation_id'])

    op.create_table(
        'evaluation_rating',
        sa.Column('id', sa.Integer(), nullable=False),
        sa.Column('evaluation_id', sa.Integer(), nullable=False),
        sa.Column('participant_id', sa.Integer(), nullable=False),
        sa.Column('session_id', sa.Integer(), nullable=True),
        sa.Column('questionnaire', sa.String(length=50), nullable=False),
        sa.Column('condition', sa.String(length=50), nullable=True),
        sa.Column('position', sa.Integer(), nullable=True),
        sa.Column('label', sa.String(length=20), nullable=True),
        sa.Column('episodes_rated', sa.JSON(), nullable=False),
        sa.Column('shown_at', UTCDateTime(), nullable=True),
        sa.Column('created_at', UTCDateTime(), nullable=False),
        sa.CheckConstraint(CONDITION, name=op.f('ck_evaluation_rating_condition')),
        _fk('evaluation_rating', 'evaluation_id', 'evaluation', 'CASCADE'),
        _fk('evaluation_rating', 'participant_id', 'participant', 'CASCADE'),
        _fk('evaluation_rating', 'session_id', 'study_session', 'SET NULL'),
        _pk('evaluation_rating'),
        sa.UniqueConstraint('evaluation_id', 'questionnaire', 'condition',
                            name='evaluation_rating_key'),
        **AUTO)
    op.create_index(op.f('ix_evaluation_rating_evaluation_id'), 'evaluation_rating',
                    ['evaluation_id'])
    op.create_index(op.f('ix_evaluation_rating_participant_id'), 'evaluation_rating',
                    ['participant_id'])

    op.create_table(
        'evaluation_rating_response',
        sa.Column('id', sa.Integer(), nullable=False),
        sa.Column('rating_id', sa.Integer(), nullable=False),
        sa.Column('response_id', sa.Integer(), nullable=False),
        _fk('evaluation_rating_response', 'rating_id', 'evaluation_rating', 'CASCADE'),
        _fk('evaluation_rating_response', 'response_id', 'survey_response', 'CASCADE'),
        _pk('evaluation_rating_response'),
        sa.UniqueConstraint('response_id', name=op.f('uq_evaluation_rating_response_response_id')),
        **AUTO)
    op.create_index(op.f('ix_evaluation_rating_response_rating_id'),
                    'evaluation_rating_response', ['rating_id'])

    op.create_table(
        'evaluation_view',
        sa.Column('id', sa.Integer(), nullable=False),
        sa.Column('evaluation_id', sa.Integer(), nullable=False),
        sa.Column('episode_id', sa.Integer(), nullable=False),
        sa.Column('session_id', sa.Integer(), nullable=True),
        sa.Column('view', sa.String(length=20), nullable=False),
        sa.Column('started_at', UTCDateTime(), nullable=False),
        _fk('evaluation_view', 'evaluation_id', 'evaluation', 'CASCADE'),
        _fk('evaluation_view', 'episode_id', 'evaluation_episode', 'CASCADE'),
        _fk('evaluation_view', 'session_id', 'study_session', 'SET NULL'),
        _pk('evaluation_view'),
        **AUTO)
    op.create_index(op.f('ix_evaluation_view_evaluation_id'), 'evaluation_view',
                    ['evaluation_id'])
    op.create_index(op.f('ix_evaluation_view_episode_id'), 'evaluation_view', ['episode_id'])


def downgrade() -> None:
    for table in ('evaluation_view', 'evaluation_rating_response', 'evaluation_rating',
                  'evaluation_episode', 'evaluation'):
        op.drop_table(table)
    with op.batch_alter_table('study', table_kwargs=AUTO) as batch_op:
        batch_op.drop_constraint(op.f('ck_study_condition_order'), type_='check')
        batch_op.drop_column('condition_order')
