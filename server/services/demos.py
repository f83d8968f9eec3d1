"""Demonstration services: process a stroke, store it with its transitions, build demo sets.

The transitions are stored with the demo (an ``.npz`` blob), so training never reprocesses
strokes; ``processing_version`` tells which processing made them. The blob also holds the
executed path of the unshifted execution and its goal (``path``, ``goal``; since blob version
2), so a server-trained policy's fidelity is measured against the paths it learned from
(:meth:`demos.demoset.DemoSet.executed`). Rows stored before then have neither; a demo set with
one of them carries no paths, and ``executed()`` processes its strokes again.
"""

from __future__ import annotations

import asyncio
import atexit
import hashlib
import io
import multiprocessing
import os
import threading
import time
from concurrent.futures import ProcessPoolExecutor
from typing import Any, NamedTuple

import numpy as np
from anyio.to_thread import run_sync as run_in_threadpool
from sqlalchemy import bindparam, select
from sqlalchemy.exc import IntegrityError
from sqlalchemy.orm import Session

from demos.demoset import DemoSet
from demos.processing import DemoRejected, DemoSummary, ProcessedDemo, process_stroke
from demos.stroke import Stroke
from demos.transitions import Transitions
from server.errors import Invalid, NotFound
from server.models import Demonstration, Participant, StudySession
from server.models.membership import StudyOption
from server.services.audit import audit
from server.services.lookup import get_or_404
from server.services.sessions import get_session
from sim.layout import layout_hash
from study.protocol import study_layouts


class DemoRejectedError(Invalid):
    """A stroke that is not a usable demonstration (422), with the participant's reason."""

    def __init__(self, rejection: DemoRejected) -> None:
        super().__init__(rejection.reason)
        self.code = rejection.code


BLOB_VERSION = 3
# 1: transitions and execution only; 2: + the executed path and its goal; 3: ``next_obs`` is
# not stored where it is the next row's ``obs`` (issue 19 item 14, below)


class StoredDemo(NamedTuple):
    """What a demonstration's blob holds."""

    transitions: Transitions
    execution: np.ndarray  # (T,) int8, which execution each transition belongs to
    path: np.ndarray | None  # (n + 1, 3) executed poses of execution 0; None before version 2
    goal: np.ndarray | None  # (2,) its goal, the end of its commands; None before version 2


def _rows_differ(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Per row, whether ``a`` and ``b`` differ in any bit (NaN and -0.0 compared exactly)."""
    a, b = np.ascontiguousarray(a), np.ascontiguousarray(b)
    return (a.view(np.uint8).reshape(len(a), -1) != b.view(np.uint8).reshape(len(b), -1)).any(1)


def pack_transitions(demo: ProcessedDemo) -> bytes:
    """The blob of a processed demo (:data:`BLOB_VERSION`).

    (decision, version 3) Within an execution a transition's ``next_obs`` is the next
    transition's ``obs``, so it is stored only for the rows where it is not (the last of each
    execution, and any other that differs in a bit): ``next_obs_rows`` and ``next_obs_at``.
    That halves the blob (320 to 175 KB for a persona's stroke), and with it the write each
    stroke's request makes. Reading it back is exact, bit for bit.
    """
    buf = io.BytesIO()
    t = demo.transitions
    obs, nxt = np.asarray(t.obs), np.asarray(t.next_obs)
    differ = np.ones(len(obs), bool)
    if len(obs) > 1:
        differ[:-1] = _rows_differ(nxt[:-1], obs[1:])
    at = np.flatnonzero(differ).astype(np.int32)
    np.savez_compressed(buf, obs=obs, action=t.action, reward=t.reward,
                        next_obs_rows=nxt[at], next_obs_at=at,
                        terminated=t.terminated, execution=demo.execution.astype(np.int8),
                        path=np.asarray(demo.path, np.float64),
                        goal=np.asarray(demo.goal, np.float64),
                        version=np.array(BLOB_VERSION, np.int8))
    return buf.getvalue()


def _next_obs(z: Any) -> np.ndarray:
    """``next_obs`` of a blob: stored whole (versions 1, 2), or rebuilt (version 3)."""
    if "next_obs" in z.files:
        return z["next_obs"]
    obs, at = z["obs"], z["next_obs_at"]
    nxt = np.empty_like(obs)
    nxt[:-1] = obs[1:]
    nxt[at] = z["next_obs_rows"]
    return nxt


def unpack_demo(blob: bytes) -> StoredDemo:
    """A blob of any version; ``path`` and ``goal`` are None in a version 1 blob."""
    with np.load(io.BytesIO(blob), allow_pickle=False) as z:
        t = Transitions(z["obs"], z["action"], z["reward"], _next_obs(z), z["terminated"])
        has_path = "path" in z.files and "goal" in z.files
        return StoredDemo(t, z["execution"], z["path"] if has_path else None,
                          z["goal"] if has_path else None)


def unpack_transitions(blob: bytes) -> tuple[Transitions, np.ndarray]:
    """A blob's transitions and the execution of each."""
    stored = unpack_demo(blob)
    return stored.transitions, stored.execution


# -- the stroke-processing pool ----------------------------------------------------------------
# Processing a stroke (spline, 16 simulated executions) is pure-Python/numpy work that held the
# GIL in the request threads: 24 participants at once gave /healthz 1.1 s. It runs in a pool of
# processes instead (cores - 1, at least 1; issue 19 item 14), started on first use and gone
# with the server: at exit normally, and within a second when the server is killed (each worker
# watches its parent).
_pool: ProcessPoolExecutor | None = None
_pool_lock = threading.Lock()


def pool_size(setting: int | None) -> int:
    """The pool's processes for ``Settings.stroke_processes`` (0: no pool)."""
    if setting is not None:
        return setting
    return max(1, (len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity")
                   else os.cpu_count() or 1) - 1)


def _watch_parent(parent: int) -> None:
    def watch() -> None:
        while os.getppid() == parent:
            time.sleep(0.5)
        os._exit(0)  # the server is gone (even by kill -9): so is its pool
    threading.Thread(target=watch, daemon=True, name="parent-watch").start()


def _pool_for(processes: int) -> ProcessPoolExecutor:
    global _pool
    with _pool_lock:
        if _pool is None:
            # spawn, not fork: the server has threads (uvicorn, the scene) a fork would copy
            _pool = ProcessPoolExecutor(max_workers=processes,
                                        mp_context=multiprocessing.get_context("spawn"),
                                        initializer=_watch_parent, initargs=(os.getpid(),))
            atexit.register(shutdown_pool)
        return _pool


def shutdown_pool() -> None:
    """Stop the pool's processes (at exit; tests)."""
    global _pool
    with _pool_lock:
        pool, _pool = _pool, None
    if pool is not None:
        pool.shutdown(wait=True, cancel_futures=True)


def pool_pids() -> list[int]:
    """The pool's process ids (none before its first stroke)."""
    with _pool_lock:
        return [] if _pool is None else [p.pid for p in _pool._processes.values()]


def _process(stroke: dict[str, Any]) -> tuple:
    """Process one stroke (in a pool process or in the caller's thread): the row's fields, or
    the rejection's problems (exceptions with their own ``__init__`` do not cross processes)."""
    try:
        demo = process_stroke(Stroke.model_validate(stroke))
    except DemoRejected as rej:
        return ("rejected", getattr(rej, "problems", None), rej.code, rej.reason)
    return ("ok", demo.summary.to_dict(), demo.processing_version, demo.transitions.size,
            pack_transitions(demo))


def _processed(out: tuple) -> tuple:
    """A :func:`_process` result as ``(summary, version, n_transitions, blob)``, or the 422."""
    if out[0] == "rejected":
        _, problems, code, reason = out
        raise DemoRejectedError(DemoRejected(problems) if problems is not None
                                else DemoRejected(code, reason))
    return out[1:]


def process(stroke: Stroke, *, processes: int | None = None) -> tuple:
    """:func:`_process` in the pool (``processes`` as ``Settings.stroke_processes``)."""
    n = pool_size(processes)
    data = stroke.model_dump()
    return _processed(_process(data) if n == 0 else _pool_for(n).submit(_process, data).result())


async def process_async(stroke: Stroke, *, processes: int | None = None) -> tuple:
    """:func:`process` for an ``async`` route: the stroke waits for the pool without holding a
    worker thread (the REST stroke endpoint; issue 19 item 14)."""
    n = pool_size(processes)
    data = stroke.model_dump()
    if n == 0:  # processing in a request thread (the server before the pool; `bench api`)
        return _processed(await run_in_threadpool(_process, data))
    pool = _pool if _pool is not None else await run_in_threadpool(_pool_for, n)  # spawns once
    return _processed(await asyncio.wrap_future(pool.submit(_process, data)))


# the study's chosen layouts (membership.options' row), built once: building a select costs as
# much as running it (issue 19 item 14)
_STUDY_LAYOUTS = select(StudyOption.layouts).where(StudyOption.study_id == bindparam("study_id"))


def check_submission(db: Session, *, participant: Participant, layout: str,
                     session_id: int | None = None) -> None:
    """What a stroke is checked against, in the step that stores it: the session it names is
    the participant's, and its layout is one the study collects demonstrations in.

    (decision, issue 19 item 14) After the processing, not before: the stroke's request then
    makes one trip to the database (a thread hop, a read and a commit fewer; a stroke waiting
    for the processing pool holds no connection either way). A stroke these checks refuse was
    processed for nothing, which only a client's mistake causes (the scene sends its own
    session and layouts)."""
    if session_id is not None:
        get_session(db, session_id, participant=participant)
    # (decision) a study that chose its layouts takes demonstrations in those only (a stroke
    # elsewhere would be stored but never counted, trained or evaluated); one that chose none
    # takes any layout, and an unknown one is the processing's 422
    picked = db.scalar(_STUDY_LAYOUTS, {"study_id": participant.study_id})
    if picked:
        chosen = study_layouts(picked)
        if layout not in chosen:
            raise Invalid(f"layout: this study collects demonstrations in "
                          f"{', '.join(chosen)} only, not {layout!r}")


def _gone(db: Session, participant_id: int) -> bool:
    """Whether the participant's row is gone (read from the database, not the session)."""
    return db.scalar(select(Participant.id).where(Participant.id == participant_id)) is None


def _withdrawn(participant_id: int) -> NotFound:
    return NotFound(f"participant {participant_id} no longer exists (withdrawn while the "
                    "stroke was processed); nothing was stored")


def store_demo(db: Session, *, participant: Participant, stroke: Stroke, processed: tuple,
               session_id: int | None = None, actor: str | None = None) -> Demonstration:
    """Store a processed stroke (:func:`process`'s result) and its audit row, committed,
    once :func:`check_submission` has passed."""
    pid = participant.id
    try:
        check_submission(db, participant=participant, layout=stroke.layout,
                         session_id=session_id)
    except NotFound:  # the session named went with its participant: say that
        if _gone(db, pid):
            raise _withdrawn(pid) from None
        raise
    summary, version, n_transitions, blob = processed
    row = Demonstration(
        participant_id=participant.id, session_id=session_id, layout=stroke.layout,
        scenario=stroke.scenario, view=stroke.view, stroke=stroke.model_dump(),
        summary=summary, kept=True, processing_version=version,
        layout_hash=layout_hash(stroke.layout),
        n_transitions=n_transitions, transitions=blob)
    db.add(row)
    try:
        db.flush()
    except IntegrityError:
        # (decision) the participant (or the session named) was withdrawn while the stroke was
        # processed: a 404 that says so, with nothing stored, instead of a 500
        db.rollback()
        if _gone(db, pid):
            raise _withdrawn(pid) from None
        if session_id is not None and db.get(StudySession, session_id) is None:
            raise NotFound(f"session {session_id} no longer exists; nothing was "
                           "stored") from None
        raise
    audit(db, actor=actor or f"participant:{participant.id}", action="demonstration.create",
          record_type="demonstration", record_id=row.id)
    db.commit()  # committed before anyone is told it was saved
    return row


def submit_demo(db: Session, *, participant: Participant, stroke: Stroke,
                session_id: int | None = None, actor: str | None = None,
                processes: int | None = None,
                timings: dict[str, float] | None = None) -> Demonstration:
    """Process and store a stroke; a rejected stroke raises 422 and stores nothing.

    ``timings``, when given, gets ``processing_ms``: the wait for the pool plus the
    processing (what `navstudy bench api` subtracts from a request's latency). The REST
    endpoint runs the same two steps with :func:`process_async` first.
    """
    db.commit()  # the caller's reads end here: no connection is held through the processing
    t0 = time.perf_counter()
    try:
        processed = process(stroke, processes=processes)
    finally:
        if timings is not None:
            timings["processing_ms"] = (time.perf_counter() - t0) * 1e3
    return store_demo(db, participant=participant, stroke=stroke, processed=processed,
                      session_id=session_id, actor=actor)


def list_demos(db: Session, *, participant_id: int, layout: str | None = None,
               kept: bool | None = None) -> list[Demonstration]:
    q = select(Demonstration).where(Demonstration.participant_id == participant_id)
    if layout is not None:
        q = q.where(Demonstration.layout == layout)
    if kept is not None:
        q = q.where(Demonstration.kept == kept)
    return list(db.scalars(q.order_by(Demonstration.id)))


def get_demo(db: Session, demo_id: int, *, participant_id: int | None = None) -> Demonstration:
    """Demonstration ``demo_id`` (with ``participant_id``: only if it is that participant's)."""
    return get_or_404(db, Demonstration, demo_id, participant_id=participant_id)


def set_kept(db: Session, *, demo: Demonstration, kept: bool, actor: str) -> Demonstration:
    demo.kept = kept
    audit(db, actor=actor, action="demonstration.keep" if kept else "demonstration.discard",
          record_type="demonstration", record_id=demo.id)
    db.commit()
    return demo


def demo_set(db: Session, *, participant: Participant, layout: str) -> DemoSet:
    """The kept demos of a participant in a layout, as the trainer's DemoSet (no reprocessing).

    With every demo's executed path and goal when all rows have them (blob version 2); else
    with none, and :meth:`DemoSet.executed` processes the strokes again.
    """
    rows = list_demos(db, participant_id=participant.id, layout=layout, kept=True)
    if not rows:
        raise Invalid(f"layout: participant {participant.code} has no kept demonstrations in "
                      f"{layout!r}")
    # Decision: a row without a hash (stored before hashes were recorded) is trained on as it
    # is; one from another version of the layout file is refused, naming the demonstrations.
    current = layout_hash(layout)
    stale = [r.id for r in rows if r.layout_hash is not None and r.layout_hash != current]
    if stale:
        raise Invalid(f"layout: demonstration(s) {', '.join(map(str, stale))} of participant "
                      f"{participant.code} were processed in another version of layout "
                      f"{layout!r} (layout hash {current[:12]} now); discard them and record "
                      f"them again, or restore that layout file")
    stored = [unpack_demo(r.transitions) for r in rows]
    parts = [d.transitions for d in stored]
    demo_idx = [np.full(d.transitions.size, i, np.int32) for i, d in enumerate(stored)]
    with_paths = all(d.path is not None for d in stored)
    return DemoSet(layout=layout, participant=participant.code,
                   transitions=Transitions.concatenate(parts), demo=np.concatenate(demo_idx),
                   execution=np.concatenate([d.execution for d in stored]),
                   strokes=[Stroke.model_validate(r.stroke) for r in rows],
                   summaries=[r.summary for r in rows],
                   processing_version=min(r.processing_version for r in rows),
                   paths=[d.path for d in stored] if with_paths else None,
                   goals=np.stack([d.goal for d in stored]) if with_paths else None)


def demo_set_hash(ds: DemoSet) -> str:
    """Content hash of a demo set (the strokes and their transitions)."""
    h = hashlib.sha256()
    for s in ds.strokes:
        h.update(s.to_json().encode())
    for a in ds.transitions:
        h.update(np.ascontiguousarray(a).tobytes())
    return h.hexdigest()


__all__ = ["DemoRejectedError", "DemoSummary", "submit_demo", "process", "pool_size",
           "pool_pids", "shutdown_pool", "list_demos", "get_demo",
           "set_kept", "demo_set", "demo_set_hash", "pack_transitions", "unpack_demo",
           "unpack_transitions", "StoredDemo", "BLOB_VERSION"]
