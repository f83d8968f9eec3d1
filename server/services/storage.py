"""A job's files in the database (``StoredFile``): store, list, and write back to a directory.

The run directory on a worker's disk is scratch; the database holds what must outlive the
worker: the last checkpoint (so another worker resumes) and the finished policy's files (so the
API serves them, on any machine). Bytes go in and out whole: a paper-scale checkpoint holds the
experience buffer (see docs/decisions/scale-out.md for its size).
"""

from __future__ import annotations

import hashlib
from collections.abc import Iterable
from pathlib import Path

from sqlalchemy import delete, select
from sqlalchemy.orm import Session

from server.models import utcnow
from server.models.storage import StoredFile
from sim.files import atomic_write


def sha256(data: bytes) -> str:
    return hashlib.sha256(data).hexdigest()


def store_file(db: Session, *, participant_id: int, job_id: int, name: str,
               data: bytes) -> StoredFile:
    """Put ``data`` as the job's file ``name`` (replacing an older version); no commit."""
    db.execute(delete(StoredFile).where(StoredFile.job_id == job_id, StoredFile.name == name))
    row = StoredFile(participant_id=participant_id, job_id=job_id, name=name, size=len(data),
                     sha256=sha256(data), data=data, updated_at=utcnow())
    db.add(row)
    db.flush()
    return row


def store_files(db: Session, *, participant_id: int, job_id: int, directory: Path,
                names: Iterable[str]) -> list[str]:
    """Store those of ``names`` that exist in ``directory``; returns the names stored."""
    stored = []
    for name in names:
        path = directory / name
        if path.is_file():
            store_file(db, participant_id=participant_id, job_id=job_id, name=name,
                       data=path.read_bytes())
            stored.append(name)
    return stored


def stored_names(db: Session, job_id: int) -> dict[str, str]:
    """The job's stored files: name -> SHA-256 (no bytes loaded)."""
    return dict(db.execute(select(StoredFile.name, StoredFile.sha256)
                           .where(StoredFile.job_id == job_id)).all())


def file_data(db: Session, job_id: int, name: str) -> bytes | None:
    return db.scalar(select(StoredFile.data).where(StoredFile.job_id == job_id,
                                                   StoredFile.name == name))


def write_back(db: Session, job_id: int, directory: Path, names: Iterable[str]) -> list[str]:
    """Write the job's stored files among ``names`` into ``directory`` where the file there is
    missing or differs (by hash); returns the names present in the database."""
    have = stored_names(db, job_id)
    present = []
    for name in names:
        digest = have.get(name)
        if digest is None:
            continue
        present.append(name)
        path = directory / name
        if path.is_file() and sha256(path.read_bytes()) == digest:
            continue
        directory.mkdir(parents=True, exist_ok=True)
        with atomic_write(path) as f:
            f.write(file_data(db, job_id, name))
    return present
