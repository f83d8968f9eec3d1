"""Shared fixtures: every shipped layout, and the database back-ends the server runs on.

``database`` is parametrised over SQLite (a file in the test's data dir) and PostgreSQL (a fresh
database in one throwaway cluster per test session, copied from a template migrated once).
"""

from __future__ import annotations

from collections.abc import Callable, Iterator

import pytest
from _services import PgCluster

from sim.layout import get_layout, layout_names


@pytest.fixture(params=layout_names())
def layout(request: pytest.FixtureRequest):
    """Every shipped layout."""
    return get_layout(request.param)


@pytest.fixture(scope="session")
def pg_cluster() -> Iterator[PgCluster]:
    """One PostgreSQL cluster for the session (started on first use, about 2 s)."""
    cluster = PgCluster.start()
    yield cluster
    cluster.stop()


@pytest.fixture(scope="session")
def pg_template(pg_cluster: PgCluster) -> str:
    """The name of a database migrated to head once; new databases are copies of it."""
    from server.db import get_engine
    from server.migrate import upgrade

    url = pg_cluster.create_database()
    upgrade(url)
    get_engine(url).dispose()  # a template must have no open connections to be copied
    return url.rsplit("/", 1)[1]


@pytest.fixture(scope="session")
def new_database_url(request: pytest.FixtureRequest) -> Callable[[str], str | None]:
    """``new(kind)``: the URL of a fresh migrated PostgreSQL database for ``"postgres"``, None
    (the data dir's SQLite file) for ``"sqlite"``."""
    def new(kind: str) -> str | None:
        if kind == "sqlite":
            return None
        cluster = request.getfixturevalue("pg_cluster")
        return cluster.create_database(template=request.getfixturevalue("pg_template"))
    return new
