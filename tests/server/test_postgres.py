"""PostgreSQL as a first-class database: the migrations on a real cluster (initdb + pg_ctl in a
temp dir, ``tests/conftest.py``), its constraints, and ids that are never reused.

The server suite itself runs on PostgreSQL through the ``server``/``shared_server`` fixtures; this
module checks what is PostgreSQL's own: the migration chain up and down, autogenerate finding no
difference, the check constraints enforced by the server, and the sequences.
"""

from __future__ import annotations

import pytest
from alembic.autogenerate import compare_metadata
from alembic.migration import MigrationContext
from alembic.script import ScriptDirectory
from sqlalchemy import inspect, select, text
from sqlalchemy.exc import IntegrityError

from alembic import command
from server.db import get_engine, session_scope
from server.migrate import alembic_config, upgrade
from server.models import Base, JobStatus, Participant, Study
from server.services.participants import create_participant
from server.services.studies import create_study


@pytest.fixture
def pg_url(pg_cluster) -> str:
    """An empty database of the session's cluster, migrated to head here."""
    url = pg_cluster.create_database()
    upgrade(url)
    yield url
    get_engine(url).dispose()


def _diff(url: str) -> list:
    with get_engine(url).connect() as conn:
        ctx = MigrationContext.configure(conn, opts={"compare_type": True})
        return compare_metadata(ctx, Base.metadata)


def test_head_on_postgres_matches_the_models(pg_url: str) -> None:
    with get_engine(pg_url).connect() as conn:
        assert conn.dialect.name == "postgresql"
        assert conn.dialect.driver == "psycopg"  # psycopg 3
        rev = MigrationContext.configure(conn).get_current_revision()
        tables = set(inspect(conn).get_table_names())
    heads = ScriptDirectory.from_config(alembic_config(pg_url)).get_heads()
    assert [rev] == heads
    assert tables == set(Base.metadata.tables) | {"alembic_version"}
    assert _diff(pg_url) == [], "models and migrations differ on PostgreSQL"


def test_downgrade_to_base_and_back_on_postgres(pg_url: str) -> None:
    command.downgrade(alembic_config(pg_url), "base")
    with get_engine(pg_url).connect() as conn:
        assert set(inspect(conn).get_table_names()) == {"alembic_version"}
    upgrade(pg_url)
    assert _diff(pg_url) == []


def test_postgres_enforces_the_check_constraints(pg_url: str) -> None:
    with session_scope(pg_url) as db:
        study = create_study(db, name="checks", actor="test")
        participant, _ = create_participant(db, study_id=study.id, actor="test")
        pid = participant.id
    values = ", ".join(f"'{s.value}'" for s in JobStatus)
    with get_engine(pg_url).connect() as conn:
        checks = conn.execute(text(
            "SELECT pg_get_constraintdef(oid) FROM pg_constraint "
            "WHERE conrelid = 'training_job'::regclass AND contype = 'c'")).scalars().all()
    assert any(all(f"'{s.value}'" in c for s in JobStatus) for c in checks), (values, checks)
    with pytest.raises(IntegrityError, match="check"):
        with get_engine(pg_url).begin() as conn:
            conn.execute(text(
                "INSERT INTO training_job (participant_id, layout, preset, config, status, "
                "epoch, total_epochs, cancel_requested, created_at) VALUES (:p, 'room', "
                "'fast', '{}', 'exploded', 0, 1, false, now())"), {"p": pid})


def test_postgres_never_reuses_a_deleted_id(pg_url: str) -> None:
    """Sequences only go forward: a participant created after a withdrawal gets a new id."""
    with session_scope(pg_url) as db:
        study = create_study(db, name="ids", actor="test")
        first, _ = create_participant(db, study_id=study.id, actor="test")
        gone = first.id
        db.delete(first)
    with session_scope(pg_url) as db:
        again, _ = create_participant(db, study_id=db.scalar(select(Study.id)), actor="test")
        assert again.id > gone
        assert db.get(Participant, gone) is None
