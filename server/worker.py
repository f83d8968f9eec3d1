"""The background worker: the huey queue and every task it runs, in one place.

``SqliteHuey`` in the data dir by default (no extra server); ``RedisHuey`` when
``NAVSTUDY_REDIS_URL`` is set, so workers on several machines share one queue. The rows in our
database, not the queue, are the source of truth; a task only carries ids.

Tasks are thin adapters (load rows, call the trainer, write rows) defined once at module level
with :func:`task`; every queue :func:`get_worker` builds carries all of them. A second task is
one more decorated function here, and ``get_worker(settings).enqueue(NAME, ...)`` to run it.
"""

from __future__ import annotations

import logging
import threading
from collections.abc import Callable
from dataclasses import dataclass
from functools import lru_cache
from typing import Any

from huey import Huey, RedisHuey, SqliteHuey
from huey.api import TaskWrapper

from server.db import session_scope
from server.services.training import orphaned_jobs, requeue_dead_jobs, run_job
from server.settings import Settings, get_settings

log = logging.getLogger("navstudy.worker")

TaskBody = Callable[..., Any]  # body(settings, *args)
TASKS: dict[str, TaskBody] = {}

TRAIN_JOB = "navstudy.train_job"
EVALUATION_EPISODES = "navstudy.evaluation_episodes"


def task(name: str) -> Callable[[TaskBody], TaskBody]:
    """Register ``body(settings, *args)`` as the task ``name`` on every worker's queue."""
    def register(body: TaskBody) -> TaskBody:
        if name in TASKS:
            raise ValueError(f"task {name!r} is already registered")
        TASKS[name] = body
        return body
    return register


@task(TRAIN_JOB)
def train_job(settings: Settings, job_id: int) -> str:
    """Train one job (the training service claims it, so a duplicate message is harmless)."""
    return run_job(job_id, settings)


@task(EVALUATION_EPISODES)
def evaluation_episodes(settings: Settings, evaluation_id: int) -> str:
    """Compute and store a prepared evaluation's episodes (those already stored are kept)."""
    from server.services.evaluation import compute_episodes

    return compute_episodes(settings, evaluation_id)


@dataclass(frozen=True)
class Worker:
    """One queue and its tasks, by name."""

    huey: Huey
    tasks: dict[str, TaskWrapper]

    def enqueue(self, name: str, *args: Any) -> None:
        """Put a call of task ``name`` on the queue (after the rows it reads are committed)."""
        self.tasks[name](*args)


def _bind(body: TaskBody, settings: Settings) -> Callable[..., Any]:
    def run(*args: Any) -> Any:
        return body(settings, *args)
    run.__doc__ = body.__doc__
    return run


@lru_cache
def get_worker(settings: Settings) -> Worker:
    """The queue for these settings, with every registered task on it."""
    if settings.redis_url:
        huey: Huey = RedisHuey("navstudy", url=settings.redis_url)
    else:
        settings.data_dir.mkdir(parents=True, exist_ok=True)
        huey = SqliteHuey("navstudy", filename=str(settings.queue_path))
    tasks = {name: huey.task(name=name, retries=0)(_bind(body, settings))
             for name, body in TASKS.items()}
    return Worker(huey=huey, tasks=tasks)


def get_huey(settings: Settings) -> Huey:
    """The huey instance for these settings (for consumers and queue inspection)."""
    return get_worker(settings).huey


def enqueue_job(settings: Settings, job_id: int) -> None:
    """Put a training job on the queue (call after the job row is committed)."""
    get_worker(settings).enqueue(TRAIN_JOB, job_id)


def enqueue_evaluation(settings: Settings, evaluation_id: int) -> None:
    """Queue the episodes of a prepared evaluation (call after its row is committed)."""
    get_worker(settings).enqueue(EVALUATION_EPISODES, evaluation_id)


def recover(settings: Settings) -> list[int]:
    """Re-enqueue jobs no living worker runs (after a crash or a kill -9); returns their ids."""
    with session_scope(settings.db_url) as db:
        ids = orphaned_jobs(db)
    for job_id in ids:
        enqueue_job(settings, job_id)
    if ids:
        log.info("re-enqueued orphaned training jobs %s", ids)
    return ids


# How often a worker looks for running jobs whose worker died (server.services.training's
# STALE_AFTER, or a dead pid on this host), so that a job moves on while its worker is gone.
WATCH_EVERY_S = 5.0


def watch_dead_workers(settings: Settings, stop: threading.Event) -> None:
    """Until ``stop``: every ``WATCH_EVERY_S`` re-enqueue the jobs of dead workers."""
    while not stop.wait(WATCH_EVERY_S):
        try:
            with session_scope(settings.db_url) as db:
                ids = requeue_dead_jobs(db)
            for job_id in ids:
                enqueue_job(settings, job_id)
            if ids:
                log.info("re-enqueued training jobs of dead workers %s", ids)
        except Exception:  # the database or the queue is away for a moment: try next time
            log.warning("looking for jobs of dead workers failed", exc_info=True)


# How often a worker compares its SQLite file with the one it opened (a stat: cheap).
WATCH_DATABASE_EVERY_S = 1.0
# The exit status of a worker whose database was deleted or replaced under it: `navstudy
# serve` does not restart such a worker (the restart would be refused, over and over).
DATABASE_GONE = 3


class DatabaseGone(RuntimeError):
    """The SQLite file this worker opened was deleted or replaced while it ran."""


def watch_database(settings: Settings, stop: threading.Event,
                   on_gone: Callable[[str], None]) -> None:
    """Until ``stop``: every ``WATCH_DATABASE_EVERY_S`` check the database file's inode.

    A worker that trains on while its data directory is gone writes nothing anyone will see
    (its writes go into the deleted file, or are refused by the engine's watch), and an idle
    one would pick the next job up from a queue whose rows no longer exist. So the first time
    the file is missing or another one, ``on_gone(reason)`` is called once and the watch ends.
    """
    from server.db import file_watch

    watch = file_watch(settings.db_url)
    if watch is None:  # PostgreSQL, in-memory SQLite: no file to lose
        return
    while not stop.wait(WATCH_DATABASE_EVERY_S):
        try:
            watch.check()
        except Exception as err:  # noqa: BLE001 (Unavailable: the reason is its message)
            on_gone(getattr(err, "message", str(err)))
            return


def run_consumer(settings: Settings | None = None, workers: int = 1) -> None:
    """Run a real huey consumer in this process until it is stopped (SIGINT/SIGTERM).

    Raises :class:`DatabaseGone` when the consumer stopped because its SQLite database file was
    deleted or replaced (logged as critical when it is noticed).
    """
    from huey.consumer import Consumer

    settings = settings or get_settings()
    recover(settings)  # opens the database: its file's identity is recorded from here on
    threading.Thread(target=watch_dead_workers, args=(settings, threading.Event()),
                     daemon=True, name="watch-dead-workers").start()
    consumer = Consumer(get_huey(settings), workers=workers, worker_type="thread",
                        periodic=False, check_worker_health=True)
    gone: list[str] = []

    def on_gone(reason: str) -> None:
        log.critical("stopping this worker: %s", reason)
        gone.append(reason)
        consumer.stop()  # the main loop ends; a task still running dies with the process

    stop_watch = threading.Event()
    threading.Thread(target=watch_database, args=(settings, stop_watch, on_gone),
                     daemon=True, name="watch-database").start()
    try:
        consumer.run()
    finally:
        stop_watch.set()
    if gone:
        raise DatabaseGone(gone[0])
