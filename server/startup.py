"""Start-up checks shared by `navstudy serve` and `navstudy worker` (light: no web, no torch)."""

from __future__ import annotations

import os

from sqlalchemy import inspect

from server.db import get_engine, sqlite_file


class MissingDatabase(RuntimeError):
    """The database to serve is not there (or is not a navstudy database)."""


def require_database(url: str, *, create: bool) -> None:
    """Refuse a missing or replaced database unless ``create`` says to make a new one.

    A data directory that vanished (deleted, unmounted, a wrong path) must not silently become
    a new empty database: every acknowledged demonstration and answer would be gone without a
    word. "Replaced" is a database file without navstudy's migration table (an empty or
    foreign file in its place).
    """
    if create:
        return
    hint = "pass --create-db (or set NAVSTUDY_CREATE_DB=1) to create a new, empty one"
    path = sqlite_file(url)
    if path is not None and not os.path.exists(path):
        raise MissingDatabase(f"no database at {path}: is the data directory the right one? "
                              f"To start a new study database, {hint}")
    if "alembic_version" not in inspect(get_engine(url)).get_table_names():
        raise MissingDatabase(f"the database at {path or url} is not a navstudy database (no "
                              f"migration history): it was replaced or never created; {hint}")


__all__ = ["MissingDatabase", "require_database"]
