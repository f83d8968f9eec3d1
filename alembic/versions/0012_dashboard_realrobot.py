"""dashboard real-robot record: ``real_robot_run``

Revision ID: 0012
Revises: 0011
Create Date: 2026-12-16 22:30:00

One row per participant whose real-robot run the experimenter marked done in the dashboard
(:class:`server.models.dashboard_realrobot.RealRobotRun`): its ``real_robot`` study session, the
policy that drove the robot, who marked it and when, and who entered the participant's
real-robot answers on their behalf. Deleted with the participant (withdrawal).
"""

from __future__ import annotations

import sqlalchemy as sa

from alembic import op
from server.models.core import UTCDateTime

revision = '0012'
down_revision = '0011'
branch_labels = None
depends_on = None


def upgrade() -> None:
    op.create_table(
        'real_robot_run',
        sa.Column('id', sa.Integer(), nullable=False),
        sa.Column('participant_id', sa.Integer(), nullable=False),
        sa.Column('session_id', sa.Integer(), nullable=True),
        sa.Column('policy_id', sa.Integer(), nullable=True),
        sa.Column('marked_by', sa.String(length=100), nullable=False),
        sa.Column('marked_at', UTCDateTime(), nullable=False),
        sa.Column('answers_entered_by', sa.String(length=100), nullable=True),
        sa.Column('answers_entered_at', UTCDateTime(), nullable=True),
        sa.ForeignKeyConstraint(['participant_id'], ['participant.id'], ondelete='CASCADE',
                                name=op.f('fk_real_robot_run_participant_id_participant')),
        sa.ForeignKeyConstraint(['policy_id'], ['policy.id'], ondelete='SET NULL',
                                name=op.f('fk_real_robot_run_policy_id_policy')),
        sa.ForeignKeyConstraint(['session_id'], ['study_session.id'], ondelete='SET NULL',
                                name=op.f('fk_real_robot_run_session_id_study_session')),
        sa.PrimaryKeyConstraint('id', name=op.f('pk_real_robot_run')),
        sa.UniqueConstraint('participant_id', name=op.f('uq_real_robot_run_participant_id')),
        sqlite_autoincrement=True,
    )


def downgrade() -> None:
    op.drop_table('real_robot_run')
