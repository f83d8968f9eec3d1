"""demonstrations and policies record the content hash of their layout

Revision ID: 0010
Revises: 0009
Create Date: 2026-12-16 21:05:00

``demonstration.layout_hash`` and ``policy.layout_hash``: the SHA-256 of the layout file's
canonical JSON (``sim.layout.Layout.content_hash``) the demonstration was processed in, and the
policy trained in. Rows that exist already keep NULL: which version of the layout they came from
was not recorded, and guessing today's would claim what nobody checked. SQLite rebuilds the
tables (batch mode), keeping them AUTOINCREMENT.
"""

from __future__ import annotations

import sqlalchemy as sa

from alembic import op

revision = '0010'
down_revision = '0009'
branch_labels = None
depends_on = None

TABLES = ("demonstration", "policy")


def upgrade() -> None:
    for table in TABLES:
        with op.batch_alter_table(table, table_kwargs={"sqlite_autoincrement": True}) as batch_op:
            batch_op.add_column(sa.Column('layout_hash', sa.String(length=64), nullable=True))


def downgrade() -> None:
    for table in TABLES:
        with op.batch_alter_table(table, table_kwargs={"sqlite_autoincrement": True}) as batch_op:
            batch_op.drop_column('layout_hash')
