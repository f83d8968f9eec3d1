"""`navstudy bench queue`: the training queue's throughput, 8 jobs batched vs one by one.

In a throwaway data dir (SQLite), ``jobs`` participants each get the front-curve persona's room
demonstrations and one queued job of the same configuration but the seed. The batched pass
runs them as the worker does, one group of up to ``jobs`` (:func:`server.services.jobrun.
run_group`); the sequential pass runs a second, identical set one job at a time (group size 1).
Each pass counts every job's updates (agent-updates) over its wall time, export and policy
rows included, so the figure is what a study waiting on the queue sees.
"""

from __future__ import annotations

import tempfile
import time
from pathlib import Path

from sqlalchemy import select

from server.db import session_scope
from server.migrate import upgrade
from server.models import EpochMetric, Participant, TrainingJob
from server.services.demos import submit_demo
from server.services.jobrun import run_group
from server.services.participants import create_participant
from server.services.studies import create_study
from server.services.training import create_job
from server.settings import Settings

# small enough for a 2-core box in a minute or two per pass, large enough that the updates
# dominate as they do in a real training
BENCH_CONFIG = {"epochs": 2, "steps_per_epoch": 1000, "prefill_steps": 500, "num_envs": 10,
                "eval_episodes": 2, "checkpoint_every": 2, "threads": 1}


def _queue(settings: Settings, name: str, jobs: int, config: dict) -> list[int]:
    from demos.personas import persona_strokes

    strokes = persona_strokes("front-curve", "room")
    ids = []
    with session_scope(settings.db_url) as db:
        study = create_study(db, name=name, actor="bench")
        for seed in range(jobs):
            p, _ = create_participant(db, study_id=study.id, actor="bench")
            participant = db.get(Participant, p.id)
            for stroke in strokes:
                submit_demo(db, participant=participant, stroke=stroke)
            ids.append(create_job(db, participant=participant, layout="room", preset_name="fast",
                                  overrides={**config, "seed": seed}, actor="bench").id)
    return ids


def _updates(settings: Settings, ids: list[int]) -> int:
    with session_scope(settings.db_url) as db:
        total = 0
        for job_id in ids:
            last = db.scalar(select(EpochMetric).where(EpochMetric.job_id == job_id)
                             .order_by(EpochMetric.epoch.desc()).limit(1))
            total += last.values["updates"] if last else 0
        return total


def bench_queue(*, jobs: int = 8, config: dict | None = None) -> dict:
    """Both passes in one run; agent-updates/s of each and their ratio."""
    config = {**BENCH_CONFIG, **(config or {})}
    with tempfile.TemporaryDirectory(prefix="navstudy-bench-queue-") as tmp:
        settings = Settings(data_dir=Path(tmp), database_url=None, redis_url=None)
        upgrade(settings.db_url)
        out = {"jobs": jobs, "config": config, "preset": "fast"}
        for mode, group in (("batched", jobs), ("sequential", 1)):
            ids = _queue(settings, mode, jobs, config)
            t0 = time.perf_counter()
            pending = list(ids)
            while pending:  # what the queue does: each task runs its job (and its group)
                outcome = run_group(pending[0], settings, group_size=group)
                if outcome not in ("succeeded", "skipped"):
                    raise RuntimeError(f"bench job {pending[0]} ended {outcome}")
                with session_scope(settings.db_url) as db:
                    pending = [j for j in pending
                               if db.get(TrainingJob, j).status in ("queued", "running")]
            wall = time.perf_counter() - t0
            updates = _updates(settings, ids)
            out[mode] = {"wall_s": round(wall, 1), "agent_updates": updates,
                         "agent_updates_per_s": round(updates / wall, 1)}
        out["speedup"] = round(out["batched"]["agent_updates_per_s"]
                               / out["sequential"]["agent_updates_per_s"], 2)
        return out
