"""Liveness and readiness: what ``/healthz`` and ``/readyz`` report.

Liveness says the process can still do its job at all: it fails only when the database file was
deleted or replaced under it (no restart of the same process can fix that, so an orchestrator
should restart it, and the restart then refuses the missing database loudly). Readiness says it
can take a participant's work now: the database takes a write, the queue answers, the data disk
has room. Worker heartbeats (of running training jobs) are reported, not required: an API may
run with no workers, and jobs then simply wait in the queue.
"""

from __future__ import annotations

import shutil
from typing import Any

from sqlalchemy import select

from server.db import file_watch, session_factory
from server.errors import AppError, database_fault
from server.models import JobStatus, TrainingJob, utcnow
from server.models.hardening_auth import HealthProbe
from server.services.training import STALE_AFTER
from server.settings import Settings


def liveness(settings: Settings) -> dict[str, Any]:
    """``{"ok": bool, "detail": str}``."""
    watch = file_watch(settings.db_url)
    try:
        if watch is not None:
            watch.check()
    except AppError as err:
        return {"ok": False, "detail": err.message}
    return {"ok": True, "detail": "alive"}


def _database(settings: Settings) -> dict[str, Any]:
    db = session_factory(settings.db_url)()
    try:
        row = db.get(HealthProbe, 1)
        if row is None:
            db.add(HealthProbe(id=1, checked_at=utcnow()))
        else:
            row.checked_at = utcnow()
        db.commit()  # a real write: a read-only or full database fails here
        return {"ok": True, "detail": "writable"}
    except AppError as err:
        return {"ok": False, "detail": err.message}
    except Exception as err:  # noqa: BLE001 (any failure is a reason not to be ready)
        return {"ok": False, "detail": database_fault(err) or f"database error: {err}"}
    finally:
        db.rollback()
        db.close()


def _queue(settings: Settings) -> dict[str, Any]:
    from server.worker import get_huey  # the queue client, only when asked

    try:
        pending = get_huey(settings).pending_count()
    except Exception as err:  # noqa: BLE001
        return {"ok": False, "detail": f"the queue does not answer: {err}"}
    where = "redis" if settings.redis_url else "sqlite"
    return {"ok": True, "detail": f"{where} queue, {pending} pending", "pending": pending}


def _disk(settings: Settings) -> dict[str, Any]:
    free_mb = shutil.disk_usage(settings.data_dir).free / 2**20
    ok = free_mb >= settings.min_free_disk_mb
    return {"ok": ok, "free_mb": round(free_mb), "required_mb": settings.min_free_disk_mb,
            "detail": "enough free space" if ok else
            f"the data disk has {free_mb:.0f} MB free, below {settings.min_free_disk_mb} MB"}


def _workers(settings: Settings) -> dict[str, Any]:
    db = session_factory(settings.db_url)()
    try:
        rows = db.execute(select(TrainingJob.id, TrainingJob.worker, TrainingJob.heartbeat_at)
                          .where(TrainingJob.status == JobStatus.RUNNING)).all()
    except Exception as err:  # noqa: BLE001
        return {"ok": True, "required": False, "detail": f"not known: {err}"}
    finally:
        db.close()
    now = utcnow()
    jobs = [{"job_id": job_id, "worker": worker,
             "heartbeat_age_s": None if beat is None else round((now - beat).total_seconds(), 1)}
            for job_id, worker, beat in rows]
    stale = sum(1 for j in jobs if j["heartbeat_age_s"] is None
                or j["heartbeat_age_s"] > STALE_AFTER.total_seconds())
    return {"ok": True, "required": False, "running_jobs": jobs, "stale": stale,
            "detail": f"{len(jobs)} running job(s), {stale} without a recent heartbeat"}


def readiness(settings: Settings) -> dict[str, Any]:
    """Every check with its detail; ``ok`` when the required ones pass."""
    checks = {"database": _database(settings), "queue": _queue(settings),
              "disk": _disk(settings), "workers": _workers(settings)}
    failed = [f"{name}: {c['detail']}" for name, c in checks.items() if not c["ok"]]
    return {"ok": not failed, "detail": "; ".join(failed) or "ready", "checks": checks}
