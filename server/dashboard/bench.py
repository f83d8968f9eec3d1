"""``navstudy bench dashboard``: how long the study overview takes with a full study.

A fresh data dir holds one study of 24 participants, each with the kept demos both layouts need
(demos per scenario × scenarios; copies of processed persona strokes, so the rows are real) and
one training job per layout (48: running with epochs, succeeded with a policy and its fidelity,
queued, failed); every second participant has an opened evaluation with its 24 stored episodes,
some watched and rated. A signed-in client then requests the overview page and the grid htmx polls,
in this process (no network), and reports p50/p95 in ms.
"""

from __future__ import annotations

import re
import statistics
import tempfile
import time
from pathlib import Path

import numpy as np

STATUSES = ("running", "succeeded", "queued", "failed")


def _seed(settings, n_participants: int) -> int:
    from demos.personas import PERSONAS, persona_strokes
    from server.db import session_scope
    from server.models import Demonstration, Policy, TrainingJob, utcnow
    from server.services import accounts, demos, membership, participants

    with session_scope(settings.db_url) as db:
        exp = accounts.create_experimenter(db, username="bench", password="bench-password")
        study = membership.create_study(db, experimenter=exp, name="bench study",
                                        demos_per_scenario=3, training_preset="fast")
        processed = {}
        for layout in ("corridor", "room"):
            for stroke in persona_strokes(PERSONAS[0], layout, seed=0):
                row = demos.submit_demo(db, participant=participants.create_participant(
                    db, study_id=study.id, actor="bench")[0], stroke=stroke)
                processed.setdefault(layout, []).append(row)
        # the helper participants above only carried the processing; start the study clean
        for pid in {r.participant_id for rows in processed.values() for r in rows}:
            participants.withdraw(db, participant_id=pid, settings=settings, actor="bench")
        for k in range(n_participants):
            p, _ = participants.create_participant(db, study_id=study.id, actor="bench")
            participants.record_consent(db, participant=p)
            for j, (layout, rows) in enumerate(processed.items()):
                for r in rows:
                    db.add(Demonstration(
                        participant_id=p.id, layout=layout, scenario=r.scenario, view=r.view,
                        stroke=r.stroke, summary=r.summary, kept=True,
                        processing_version=r.processing_version,
                        n_transitions=r.n_transitions, transitions=r.transitions))
                status = STATUSES[(k + j) % len(STATUSES)]
                job = TrainingJob(participant_id=p.id, layout=layout, preset="fast",
                                  config={}, status=status, total_epochs=40,
                                  epoch=40 if status == "succeeded" else 13,
                                  started_at=utcnow(), error="RuntimeError: bench"
                                  if status == "failed" else None)
                db.add(job)
                db.flush()
                if status == "succeeded":  # (the policy directory is never read here)
                    rng = np.random.default_rng(k)
                    db.add(Policy(participant_id=p.id, job_id=job.id, layout=layout,
                                  directory=f"policies/job_{job.id:06d}", config={},
                                  demo_set_hash="0" * 64, seed=0, code_version="bench",
                                  fidelity={"success_demo_starts": 1.0,
                                            "success_random_starts": float(rng.uniform(.8, 1))}))
            if k % 2:
                _evaluation(db, p.id, watched=k)
            db.commit()
        return study.id


def _evaluation(db, participant_id: int, watched: int) -> None:
    """A prepared and opened evaluation with its 24 stored episodes (tiny trajectories), the
    first ``watched`` of them shown and each fully watched condition rated."""
    from server.models import utcnow
    from server.models.evaluation import (
        Evaluation,
        EvaluationEpisode,
        EvaluationRating,
        EvaluationView,
    )
    from study.conditions import LABELS, PAPER_ORDER
    from study.protocol import EvaluationPlan

    order = [str(c) for c in PAPER_ORDER]
    ev = Evaluation(participant_id=participant_id, design="fixed", rank=0, order=order,
                    labels=dict(zip(order, LABELS, strict=True)), policy_ids={},
                    status="ready", prepared_by="bench", opened_at=utcnow())
    db.add(ev)
    db.flush()
    plan = EvaluationPlan(tuple(order))
    eps = [EvaluationEpisode(evaluation_id=ev.id, condition=s.condition, layout=s.layout,
                             scenario=s.scenario, controller={"kind": "planner"},
                             layout_hash="0" * 64, seed=0, start=[0, 0, 0], goal=[0, 0],
                             human=[0, 0, 0], outcome="success", steps=1,
                             trajectory=[[0, 0, 0, 0, 0, 0]], metrics={})
           for s in plan.episodes]
    db.add_all(eps)
    db.flush()
    db.add_all([EvaluationView(evaluation_id=ev.id, episode_id=e.id, view="eye")
                for e in eps[:watched]])
    per = plan.episodes_per_condition()
    for i, cond in enumerate(order[:watched // per]):
        db.add(EvaluationRating(evaluation_id=ev.id, participant_id=participant_id,
                                questionnaire="evaluation", condition=cond, position=i + 1,
                                label=LABELS[i], episodes_rated=[e.id for e in eps[
                                    i * per:(i + 1) * per]]))


def bench_dashboard(*, participants: int = 24, requests: int = 40) -> dict:
    """p50/p95 (ms) of the overview page and of its polled grid."""
    from fastapi.testclient import TestClient

    from server.app import create_app
    from server.settings import Settings

    with tempfile.TemporaryDirectory() as tmp:
        settings = Settings(data_dir=Path(tmp), database_url=None, redis_url=None)
        app = create_app(settings)
        study_id = _seed(settings, participants)
        with TestClient(app) as client:
            page = client.get("/login")
            token = re.search(r'name="csrf" value="([^"]+)"', page.text).group(1)
            r = client.post("/login", data={"username": "bench", "password": "bench-password",
                                            "csrf": token}, follow_redirects=False)
            assert r.status_code == 303, r.text
            from server.db import session_scope
            from server.services import membership
            with session_scope(settings.db_url) as db:  # the bench measures; nothing starts
                from server.models import Experimenter
                exp = db.query(Experimenter).filter_by(username="bench").one()
                membership.set_auto_train(db, by=exp, study_id=study_id, on=False)
            out = {}
            for name, path in (("overview", f"/studies/{study_id}"),
                               ("grid", f"/studies/{study_id}/grid")):
                client.get(path)  # warm-up: templates compiled, caches filled
                times = []
                for _ in range(requests):
                    t0 = time.perf_counter()
                    resp = client.get(path)
                    times.append((time.perf_counter() - t0) * 1e3)
                    assert resp.status_code == 200, resp.text[:200]
                rows = resp.text.count('<tr id="row-')
                q = statistics.quantiles(times, n=20)
                out[name] = {"p50_ms": round(statistics.median(times), 1),
                             "p95_ms": round(q[18], 1), "rows": rows}
    return {"participants": participants, "jobs": 2 * participants,
            "demos": 2 * participants * 12, "requests": requests, **out}
