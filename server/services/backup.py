"""Backups, restores and the traces of a withdrawal (issue 19, items 5 and 9).

- :func:`backup`: an online, consistent copy while the server writes. SQLite: the backup API
  (one step, so the copy is one snapshot, WAL frames included); PostgreSQL: ``pg_dump`` (one
  transaction-consistent snapshot, custom format).
- :func:`restore`: the copy replaces the database, is migrated to head, and then every
  withdrawal recorded after the copy was taken is applied again: a restore never brings a
  withdrawn participant back. The withdrawals are read, before anything is replaced, from the
  current database (if it can be read) and from the withdrawal journal beside it
  (``withdrawals.jsonl`` in the data directory, written before a withdrawal is acknowledged),
  so they survive a lost or corrupted database too. A journal line holds what the
  ``withdrawal`` row holds: participant id, study id, code hash; no personal data.
- :func:`truncate_wal`: after a withdrawal, the SQLite write-ahead log still holds the deleted
  rows' old pages until a checkpoint; it is checkpointed and truncated to zero bytes.

Stop the server and the workers before a restore (the CLI says so); a backup needs no stop.
"""

from __future__ import annotations

import json
import logging
import os
import shutil
import sqlite3
import subprocess
import tempfile
from dataclasses import dataclass
from pathlib import Path

from sqlalchemy import select
from sqlalchemy.engine import make_url
from sqlalchemy.orm import Session

from server.db import get_engine, session_scope
from server.errors import AppError
from server.models.withdrawal import Withdrawal
from server.settings import Settings

log = logging.getLogger("navstudy.backup")
JOURNAL = "withdrawals.jsonl"


class BackupError(AppError):
    status_code = 500


# -- withdrawal traces ------------------------------------------------------------------------
def truncate_wal(db: Session, *, attempts: int = 5) -> bool:
    """Checkpoint SQLite's write-ahead log into the database file and truncate it to zero
    bytes; True when done (nothing to do on PostgreSQL). A reader still on an older snapshot
    keeps it busy; TRUNCATE waits for it (busy_timeout) and is tried again."""
    engine = db.get_bind()
    if engine.dialect.name != "sqlite":
        return True
    with engine.connect() as conn:
        for _ in range(attempts):
            busy, _log, _done = conn.exec_driver_sql("PRAGMA wal_checkpoint(TRUNCATE)").one()
            if busy == 0:
                return True
    log.warning("the write-ahead log could not be truncated after a withdrawal (readers busy);"
                " the next checkpoint will")
    return False


def journal_path(settings: Settings) -> Path:
    return settings.data_dir / JOURNAL


def journal_withdrawal(settings: Settings, record: Withdrawal) -> None:
    """Append the withdrawal to the journal and fsync it (before the commit acknowledges it)."""
    line = json.dumps({"participant_id": record.withdrawn_participant_id,
                       "study_id": record.study_id, "code_hash": record.code_hash})
    path = journal_path(settings)
    path.parent.mkdir(parents=True, exist_ok=True)
    with open(path, "a", encoding="utf-8") as f:
        f.write(line + "\n")
        f.flush()
        os.fsync(f.fileno())


@dataclass(frozen=True)
class WithdrawalRecord:
    participant_id: int
    study_id: int
    code_hash: str


def _journal_records(settings: Settings) -> list[WithdrawalRecord]:
    path = journal_path(settings)
    if not path.exists():
        return []
    out = []
    for n, line in enumerate(path.read_text(encoding="utf-8").splitlines(), 1):
        if not line.strip():
            continue
        try:
            d = json.loads(line)
            out.append(WithdrawalRecord(int(d["participant_id"]), int(d["study_id"]),
                                        str(d["code_hash"])))
        except (ValueError, KeyError, TypeError):
            # a torn last line (a crash while appending, before the withdrawal committed)
            log.warning("withdrawal journal line %d is unreadable; skipped", n)
    return out


def _db_records(url: str) -> list[WithdrawalRecord]:
    """The withdrawal rows of the database at ``url``; none when it cannot be read."""
    try:
        with session_scope(url) as db:
            return [WithdrawalRecord(w.withdrawn_participant_id, w.study_id, w.code_hash)
                    for w in db.scalars(select(Withdrawal))]
    except Exception as err:  # a missing, corrupted or older database: the journal remains
        log.warning("withdrawals of the current database not readable (%s); using the journal",
                    err.__class__.__name__)
        return []


# -- backup -----------------------------------------------------------------------------------
def _sqlite_path(url: str) -> Path:
    return Path(make_url(url).database)


def _pg_uri(url: str) -> str:
    return make_url(url).set(drivername="postgresql").render_as_string(hide_password=False)


def backup(settings: Settings, path: Path) -> dict:
    """Copy the database to ``path`` while it is in use; returns what was copied."""
    url = settings.db_url
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    if url.startswith("sqlite"):
        src_path = _sqlite_path(url)
        if not src_path.exists():
            raise BackupError(f"no database at {src_path}")
        fd, tmp = tempfile.mkstemp(prefix=".backup-", dir=path.parent)
        os.close(fd)
        try:
            src = sqlite3.connect(src_path, timeout=10)
            dst = sqlite3.connect(tmp)
            with dst:
                src.backup(dst)  # pages=-1: one step, one snapshot of the database
            check = dst.execute("PRAGMA integrity_check").fetchone()[0]
            dst.execute("PRAGMA journal_mode=DELETE")  # one self-contained file
            dst.close()
            src.close()
            if check != "ok":
                raise BackupError(f"the copy failed its integrity check: {check}")
            with open(tmp, "rb") as f:
                os.fsync(f.fileno())
            os.replace(tmp, path)
        finally:
            if os.path.exists(tmp):
                os.unlink(tmp)
        kind = "sqlite"
    else:
        _run(["pg_dump", "--format=custom", "--no-owner", f"--file={path}", _pg_uri(url)])
        kind = "pg_dump"
    return {"backup": str(path), "kind": kind, "bytes": path.stat().st_size}


def _run(cmd: list[str]) -> None:
    if shutil.which(cmd[0]) is None:
        raise BackupError(f"{cmd[0]} is not installed (the PostgreSQL client tools)")
    res = subprocess.run(cmd, capture_output=True, text=True)
    if res.returncode != 0:
        raise BackupError(f"{cmd[0]} failed: {res.stderr.strip()[-500:]}")


# -- restore ----------------------------------------------------------------------------------
def restore(settings: Settings, path: Path) -> dict:
    """Replace the database with the backup at ``path``, migrate it, and apply again every
    withdrawal the backup does not know of (stop the server and workers first)."""
    from server.migrate import upgrade
    from server.services.participants import reapply_withdrawal

    url = settings.db_url
    path = Path(path)
    if not path.is_file():
        raise BackupError(f"no backup file at {path}")
    known = {r.participant_id: r for r in _journal_records(settings) + _db_records(url)}
    if url.startswith("sqlite"):
        src = sqlite3.connect(f"file:{path}?mode=ro", uri=True)
        try:
            check = src.execute("PRAGMA integrity_check").fetchone()[0]
            tables = {r[0] for r in src.execute("SELECT name FROM sqlite_master")}
            if check != "ok" or "alembic_version" not in tables:
                raise BackupError(f"{path} is not a sound navstudy database ({check})")
            get_engine.cache_clear()  # no pooled connection may keep the old database open
            live = _sqlite_path(url)
            live.parent.mkdir(parents=True, exist_ok=True)
            dst = sqlite3.connect(live, timeout=10)
            with dst:
                src.backup(dst)
            dst.execute("PRAGMA wal_checkpoint(TRUNCATE)")
            dst.close()
        finally:
            src.close()
    else:
        _run(["pg_restore", "--clean", "--if-exists", "--no-owner", "--single-transaction",
              f"--dbname={_pg_uri(url)}", str(path)])
    upgrade(url)
    with session_scope(url) as db:
        have = set(db.scalars(select(Withdrawal.withdrawn_participant_id)))
    reapplied = []
    for pid, record in sorted(known.items()):
        if pid not in have:
            with session_scope(url) as db:
                reapply_withdrawal(db, record=record, settings=settings)
            reapplied.append(pid)
    return {"restored": str(path), "withdrawals_reapplied": len(reapplied)}
