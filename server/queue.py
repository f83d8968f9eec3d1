"""The training queue (huey): a thin adapter from "run job N" to the training service.

``SqliteHuey`` in the data dir by default (no extra server); ``RedisHuey`` when
``NAVSTUDY_REDIS_URL`` is set, so workers on several machines share one queue. The job row in
our database, not the queue, is the source of truth; the task only carries the job id.
"""

from __future__ import annotations

import logging
from functools import lru_cache

from huey import Huey, RedisHuey, SqliteHuey

from server.db import session_scope
from server.services.training import orphaned_jobs, run_job
from server.settings import Settings, get_settings

TASK_NAME = "navstudy.train_job"
log = logging.getLogger("navstudy.queue")


@lru_cache
def get_huey(settings: Settings) -> Huey:
    """The queue for these settings, with the training task registered on it."""
    if settings.redis_url:
        huey: Huey = RedisHuey("navstudy", url=settings.redis_url)
    else:
        settings.data_dir.mkdir(parents=True, exist_ok=True)
        huey = SqliteHuey("navstudy", filename=str(settings.queue_path))

    def train_job(job_id: int) -> str:
        return run_job(job_id, settings)

    _TASKS[id(huey)] = huey.task(name=TASK_NAME, retries=0)(train_job)
    return huey


_TASKS: dict[int, object] = {}


def enqueue_job(settings: Settings, job_id: int) -> None:
    """Put a job on the queue (call after the job row is committed)."""
    _TASKS[id(get_huey(settings))](job_id)


def recover(settings: Settings) -> list[int]:
    """Re-enqueue jobs no living worker runs (after a crash or a kill -9); returns their ids."""
    with session_scope(settings.db_url) as db:
        ids = orphaned_jobs(db)
    for job_id in ids:
        enqueue_job(settings, job_id)
    if ids:
        log.info("re-enqueued orphaned training jobs %s", ids)
    return ids


def run_consumer(settings: Settings | None = None, workers: int = 1) -> None:
    """Run a real huey consumer in this process until it is stopped (SIGINT/SIGTERM)."""
    from huey.consumer import Consumer

    settings = settings or get_settings()
    recover(settings)
    consumer = Consumer(get_huey(settings), workers=workers, worker_type="thread",
                        periodic=False, check_worker_health=True)
    consumer.run()
