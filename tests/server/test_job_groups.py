"""The queue batches: waiting jobs of one layout with equal configurations apart from the seed
train together on the stacked learner, each keeping its own progress, cancel, checkpoint and
policy. A member cancelled mid-run leaves without disturbing the others: their results equal a
run of the same seed trained alone, value by value."""

from __future__ import annotations

import threading
from pathlib import Path

from _procs import TINY, room_strokes
from sqlalchemy import select

from server.db import session_scope
from server.migrate import upgrade
from server.models import EpochMetric, Participant, Policy, TrainingJob
from server.services.demos import submit_demo
from server.services.jobrun import run_group
from server.services.participants import create_participant
from server.services.storage import stored_names
from server.services.studies import create_study
from server.services.training import cancel_job, create_job, get_job
from server.settings import Settings

CONFIG = {**TINY, "epochs": 4, "steps_per_epoch": 200}


def jobs(settings: Settings, seeds: list[int], config: dict = CONFIG) -> list[int]:
    """One participant per seed, with the persona's demonstrations and a queued job."""
    out = []
    with session_scope(settings.db_url) as db:
        study = create_study(db, name=f"groups {len(seeds)} {seeds}", actor="test")
        for seed in seeds:
            p, _ = create_participant(db, study_id=study.id, actor="test")
            participant = db.get(Participant, p.id)
            for stroke in room_strokes():
                submit_demo(db, participant=participant, stroke=stroke)
            out.append(create_job(db, participant=participant, layout="room",
                                  overrides={**config, "seed": seed}, actor="test").id)
    return out


def rows(settings: Settings, job_id: int) -> dict[int, dict]:
    with session_scope(settings.db_url) as db:
        return {m.epoch: {k: v for k, v in m.values.items() if k != "elapsed_s"}
                for m in db.scalars(select(EpochMetric).where(EpochMetric.job_id == job_id))}


def state(settings: Settings, job_id: int) -> TrainingJob:
    with session_scope(settings.db_url) as db:
        return db.get(TrainingJob, job_id)


def test_a_group_trains_together_and_a_cancelled_member_leaves(tmp_path: Path) -> None:
    settings = Settings(data_dir=tmp_path, database_url=None, redis_url=None)
    upgrade(settings.db_url)
    a, b, c = jobs(settings, [1, 2, 3])
    other = jobs(settings, [4], {**CONFIG, "hidden": [16, 16]})[0]  # another config: not grouped
    cancelled = threading.Event()

    def cancel_b_after_its_first_epoch() -> None:
        while state(settings, b).epoch < 1:
            threading.Event().wait(0.05)
        with session_scope(settings.db_url) as db:
            cancel_job(db, job=get_job(db, b), actor="test")
        cancelled.set()

    watcher = threading.Thread(target=cancel_b_after_its_first_epoch, daemon=True)
    watcher.start()
    assert run_group(a, settings) == "succeeded"
    watcher.join(timeout=60)
    assert cancelled.is_set()
    # all three ran in this one call: b left cancelled, a and c finished with a policy each
    sa, sb, sc = (state(settings, j) for j in (a, b, c))
    assert (sa.status, sb.status, sc.status) == ("succeeded", "cancelled", "succeeded")
    assert sa.worker == sb.worker == sc.worker
    assert 1 <= sb.epoch < CONFIG["epochs"] and sa.epoch == sc.epoch == CONFIG["epochs"]
    assert state(settings, other).status == "queued"  # a different config waits for its turn
    with session_scope(settings.db_url) as db:
        policies = {p.job_id: p for p in db.scalars(select(Policy))}
        assert set(policies) == {a, c}
        assert policies[a].seed == 1 and policies[c].seed == 3
        for j in (a, c):
            assert {"checkpoint.pt", "policy.onnx", "policy.ts"} <= set(stored_names(db, j))
        assert "checkpoint.pt" in stored_names(db, b)  # resumable, should it be re-queued
    assert sorted(rows(settings, b)) == list(range(1, sb.epoch + 1))

    # each member's numbers are those of its seed trained alone
    alone = jobs(settings, [3])[0]
    assert run_group(alone, settings, group_size=1) == "succeeded"
    assert rows(settings, c) == rows(settings, alone)
    assert sorted(rows(settings, c)) == list(range(1, CONFIG["epochs"] + 1))


def test_a_policy_records_the_precision_its_run_resolved_never_auto(tmp_path: Path) -> None:
    """precision=auto is resolved by the trainer; the policy row (what the dashboard and REST
    show) names the precision really trained in, and the member's own seed."""
    settings = Settings(data_dir=tmp_path, database_url=None, redis_url=None)
    upgrade(settings.db_url)
    (job,) = jobs(settings, [5], {**CONFIG, "epochs": 1, "precision": "auto"})
    assert run_group(job, settings) == "succeeded"
    with session_scope(settings.db_url) as db:
        policy = db.scalars(select(Policy).where(Policy.job_id == job)).one()
        assert policy.config["precision"] in ("fp32", "bf16")
        assert policy.config["seed"] == 5 and policy.seed == 5
        assert get_job(db, job).config["precision"] == "auto"  # what was asked stays recorded
