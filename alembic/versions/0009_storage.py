"""storage: a job's checkpoint and policy files in the database (table stored_file)

Revision ID: 0009
Revises: 0008
Create Date: 2026-12-16 19:20:00

Workers on other machines share no filesystem: each checkpoint and each finished policy's files
are stored in ``stored_file`` (bytes, size, SHA-256), one row per job and file name. A row
cascades with its job and its participant. Policies stored before this revision keep their
files in the data dir, where the API still finds them.
"""

from __future__ import annotations

import sqlalchemy as sa

import server.models
from alembic import op

revision = '0009'
down_revision = '0008'
branch_labels = None
depends_on = None


def upgrade() -> None:
    op.create_table(
        'stored_file',
        sa.Column('id', sa.Integer(), nullable=False),
        sa.Column('participant_id', sa.Integer(), nullable=False),
        sa.Column('job_id', sa.Integer(), nullable=False),
        sa.Column('name', sa.String(length=100), nullable=False),
        sa.Column('size', sa.Integer(), nullable=False),
        sa.Column('sha256', sa.String(length=64), nullable=False),
        sa.Column('data', sa.LargeBinary(), nullable=False),
        sa.Column('updated_at', server.models.UTCDateTime(), nullable=False),
        sa.ForeignKeyConstraint(['job_id'], ['training_job.id'],
                                name=op.f('fk_stored_file_job_id_training_job'),
                                ondelete='CASCADE'),
        sa.ForeignKeyConstraint(['participant_id'], ['participant.id'],
                                name=op.f('fk_stored_file_participant_id_participant'),
                                ondelete='CASCADE'),
        sa.PrimaryKeyConstraint('id', name=op.f('pk_stored_file')),
        sa.UniqueConstraint('job_id', 'name', name='job_file'),
        sqlite_autoincrement=True,
    )
    with op.batch_alter_table('stored_file', schema=None) as batch_op:
        batch_op.create_index(batch_op.f('ix_stored_file_participant_id'), ['participant_id'],
                              unique=False)


def downgrade() -> None:
    with op.batch_alter_table('stored_file', schema=None) as batch_op:
        batch_op.drop_index(batch_op.f('ix_stored_file_participant_id'))
    op.drop_table('stored_file')
