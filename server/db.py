"""Engine and sessions. SQLite gets WAL, foreign keys and secure delete on every connection."""

from __future__ import annotations

import logging
import os
from collections.abc import Iterator
from contextlib import contextmanager
from functools import lru_cache

from sqlalchemy import create_engine, event
from sqlalchemy.engine import Engine, make_url
from sqlalchemy.orm import Session, sessionmaker

from server.errors import Unavailable

log = logging.getLogger("navstudy.server")


def _sqlite_pragmas(dbapi_conn: object, _record: object) -> None:
    cur = dbapi_conn.cursor()
    cur.execute("PRAGMA foreign_keys=ON")
    cur.execute("PRAGMA journal_mode=WAL")
    cur.execute("PRAGMA synchronous=NORMAL")  # with WAL: durable at checkpoint, safe on crash
    cur.execute("PRAGMA busy_timeout=10000")  # workers and the API write concurrently
    # a withdrawn participant's data must not survive in free pages: deletes overwrite it
    cur.execute("PRAGMA secure_delete=ON")
    cur.close()


def sqlite_file(url: str) -> str | None:
    """The file of a SQLite URL (None for other databases and in-memory SQLite)."""
    u = make_url(url)
    if not u.drivername.startswith("sqlite") or u.database in (None, "", ":memory:"):
        return None
    return os.path.abspath(u.database)


class FileWatch:
    """The SQLite file an engine opened, by inode: deleted or replaced means stop writing.

    An open SQLite connection keeps writing into a deleted file, so without this check every
    write after ``rm -r var`` still answered 201 and was lost at the next start. Once the file
    was opened, every connection checkout compares its (device, inode) with the first one and
    raises :class:`Unavailable` (503, logged) when it is missing or different.
    """

    def __init__(self, path: str) -> None:
        self.path = path
        self.identity: tuple[int, int] | None = None

    def _current(self) -> tuple[int, int] | None:
        try:
            st = os.stat(self.path)
        except FileNotFoundError:
            return None
        return st.st_dev, st.st_ino

    def record(self, *_: object) -> None:
        if self.identity is None:
            self.identity = self._current()

    def check(self, *_: object) -> None:
        if self.identity is None or self._current() == self.identity:
            return
        what = "deleted" if self._current() is None else "replaced"
        message = (f"the database file {self.path} was {what} while the server was running; "
                   "nothing more is saved. Restore the data directory and restart (a restart "
                   "on a missing database is refused unless --create-db is given)")
        log.critical("%s", message)
        raise Unavailable(message)


def file_watch(url: str) -> FileWatch | None:
    """The watch of ``url``'s engine (SQLite files only)."""
    return getattr(get_engine(url), "navstudy_file_watch", None)


@lru_cache
def get_engine(url: str) -> Engine:
    """One engine per URL (per process)."""
    if url.startswith("sqlite"):
        engine = create_engine(url, connect_args={"check_same_thread": False, "timeout": 10})
        event.listen(engine, "connect", _sqlite_pragmas)
        path = sqlite_file(url)
        if path is not None:
            watch = FileWatch(path)
            event.listen(engine, "do_connect", watch.check)  # before sqlite creates a new file
            event.listen(engine, "connect", watch.record)
            event.listen(engine, "checkout", watch.check)
            engine.navstudy_file_watch = watch  # type: ignore[attr-defined]
        return engine
    return create_engine(url, pool_pre_ping=True)


@lru_cache
def session_factory(url: str) -> sessionmaker[Session]:
    return sessionmaker(get_engine(url), expire_on_commit=False)


@contextmanager
def session_scope(url: str) -> Iterator[Session]:
    """A session that commits on success and rolls back on any error."""
    session = session_factory(url)()
    try:
        yield session
        session.commit()
    except BaseException:
        session.rollback()
        raise
    finally:
        session.close()
