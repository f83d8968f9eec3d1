"""Engine and sessions. SQLite gets WAL, foreign keys and secure delete on every connection."""

from __future__ import annotations

import logging
import os
import sqlite3
import threading
from collections.abc import Iterator
from contextlib import contextmanager
from functools import lru_cache
from urllib.parse import quote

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


# SQLite's own threshold: a commit that takes the WAL past this many pages checkpoints it
WAL_AUTOCHECKPOINT_PAGES = 1000


def _autocheckpoint(engine: Engine) -> None:
    """Each connection checked out of ``engine`` checkpoints at commit time unless a
    :class:`WalCheckpointer` does that for the engine (then ``wal_autocheckpoint=0``)."""

    def checkout(dbapi_conn: sqlite3.Connection, record: object, _proxy: object) -> None:
        wanted = 0 if getattr(engine, "navstudy_checkpointer", None) else WAL_AUTOCHECKPOINT_PAGES
        if record.info.get("wal_autocheckpoint") != wanted:  # type: ignore[attr-defined]
            dbapi_conn.execute(f"PRAGMA wal_autocheckpoint={wanted}")
            record.info["wal_autocheckpoint"] = wanted  # type: ignore[attr-defined]

    event.listen(engine, "checkout", checkout)


class WalCheckpointer:
    """Checkpoints a SQLite file's write-ahead log from a thread of its own.

    (decision, issue 19 item 14; docs/decisions/stroke-latency.md) By default the commit that
    takes the WAL past 1000 pages (4 MB) copies them into the database file and syncs it, in the
    request that happened to commit: with 250-290 KB transitions per stroke, one stroke in
    about fifteen, and those commits made the tail of the stroke endpoint (its p99 in the
    handler 50-88 ms with them, 22-52 ms without, same load). The API process (its lifespan,
    :func:`server.app.create_app`) therefore runs this instead: its connections do not
    checkpoint, and every ``interval`` seconds in which the WAL changed this thread runs a
    PASSIVE checkpoint, which waits for no reader or writer (sqlite3 releases the GIL while
    it works). Other processes (workers, commands) keep SQLite's default.
    """

    def __init__(self, url: str, *, interval: float = 0.5) -> None:
        path = sqlite_file(url)
        if path is None:
            raise ValueError(f"not a SQLite file database: {url}")
        self.url, self.path, self.interval = url, path, interval
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self._seen: tuple[int, int] | None = None

    def _wal(self) -> tuple[int, int] | None:
        try:
            st = os.stat(self.path + "-wal")
        except FileNotFoundError:
            return None
        return st.st_mtime_ns, st.st_size

    def checkpoint(self) -> tuple[int, int, int]:
        """One PASSIVE checkpoint: SQLite's (busy, frames in the WAL, frames checkpointed)."""
        # mode=rw: a deleted database is never created again here (FileWatch reports it)
        conn = sqlite3.connect(f"file:{quote(self.path)}?mode=rw", uri=True, timeout=10)
        try:
            busy, log_frames, done = conn.execute("PRAGMA wal_checkpoint(PASSIVE)").fetchone()
        finally:
            conn.close()
        return busy, log_frames, done

    def _run(self) -> None:
        while not self._stop.wait(self.interval):
            wal = self._wal()
            if wal is None or wal == self._seen:
                continue
            try:
                self.checkpoint()
                self._seen = self._wal()
            except sqlite3.Error as err:  # the file went (FileWatch reports it): try again
                log.warning("WAL checkpoint of %s failed: %s", self.path, err)

    def start(self) -> WalCheckpointer:
        engine = get_engine(self.url)
        engine.navstudy_checkpointer = self  # type: ignore[attr-defined]
        self._thread = threading.Thread(target=self._run, daemon=True,
                                        name="navstudy-wal-checkpoint")
        self._thread.start()
        return self

    def stop(self) -> None:
        """Stop the thread and hand checkpointing back to the commits (then checkpoint once)."""
        engine = get_engine(self.url)
        if getattr(engine, "navstudy_checkpointer", None) is self:
            engine.navstudy_checkpointer = None  # type: ignore[attr-defined]
        self._stop.set()
        if self._thread is not None:
            self._thread.join()
        try:
            self.checkpoint()
        except sqlite3.Error as err:  # e.g. the file is gone
            log.warning("WAL checkpoint of %s failed: %s", self.path, err)


@lru_cache
def get_engine(url: str) -> Engine:
    """One engine per URL (per process)."""
    if url.startswith("sqlite"):
        engine = create_engine(url, connect_args={"check_same_thread": False, "timeout": 10})
        event.listen(engine, "connect", _sqlite_pragmas)
        _autocheckpoint(engine)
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
