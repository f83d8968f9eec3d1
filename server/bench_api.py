"""`navstudy bench api`: concurrent simulated participants submitting strokes over HTTP.

Starts a real API server process (uvicorn, its own temporary data dir and SQLite database),
then N participants at once, each submitting S persona strokes with their own invite token.
Reports end-to-end latency percentiles, the server-reported processing time (``Server-Timing``:
the wait for the stroke-processing pool plus the processing) and the latency *excluding* it
(HTTP, auth, the DB write, queueing, JSON), and ``/healthz`` probed ten times a second during
the load. Each run first sends ten strokes and probes one at a time (the single-request time
on this machine now, which the loaded p99s are divided by), and splits the time excluding
processing into its parts from the server's own ``Navstudy-Timing`` (outside the app, around
the route function, in it). By default the same load runs twice, each on a fresh server: first with
processing in the request threads (the server before issue 19 item 14), then with the pool.
"""

from __future__ import annotations

import os
import socket
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

import httpx
import numpy as np

from demos.personas import PERSONAS, persona_strokes
from server.db import session_scope
from server.migrate import upgrade
from server.services.demos import pool_size
from server.services.participants import create_participant
from server.services.studies import create_study
from server.settings import Settings


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _wait_up(url: str, proc: subprocess.Popen, timeout: float = 300.0) -> None:
    t0 = time.monotonic()
    while time.monotonic() - t0 < timeout:
        if proc.poll() is not None:
            raise RuntimeError("the API server exited during start-up")
        try:
            if httpx.get(f"{url}/healthz", timeout=1.0).status_code == 200:
                return
        except httpx.HTTPError:
            pass
        time.sleep(0.2)
    raise RuntimeError(f"the API server did not answer within {timeout:.0f} s")


def _pct(a: list[float] | np.ndarray, q: float) -> float:
    a = np.asarray(a, dtype=float)
    a = a[~np.isnan(a)]
    return round(float(np.percentile(a, q)), 2) if len(a) else float("nan")


def _ratio(a: float, b: float) -> float:
    return round(a / b, 1) if b > 0 else float("nan")


def _timings(header: str) -> dict[str, float]:
    """``Server-Timing: processing;dur=1.5, handler;dur=3.0`` as ``{"processing": 1.5, ...}``."""
    out = {}
    for metric in header.split(","):
        name, _, dur = metric.strip().partition(";dur=")
        if name and dur:
            out[name] = float(dur)
    return out


def _run_load(settings: Settings, tokens: list[tuple[int, str]], pool: list, *,
              processes: int | None, strokes: int, think_s: float, seed: int) -> dict:
    """One server process (stroke processing as ``processes`` says) under the load."""
    participants = len(tokens)
    port = _free_port()
    env = {**os.environ, "NAVSTUDY_DATA_DIR": str(settings.data_dir)}
    env.pop("NAVSTUDY_STROKE_PROCESSES", None)
    if processes is not None:
        env["NAVSTUDY_STROKE_PROCESSES"] = str(processes)
    proc = subprocess.Popen([sys.executable, "-m", "uvicorn", "--factory",
                             "server.app:create_app", "--host", "127.0.0.1", "--port",
                             str(port), "--log-level", "warning"], env=env)
    url = f"http://127.0.0.1:{port}"
    try:
        _wait_up(url, proc)
        # one stroke before the clock starts: the pool's processes start on first use
        pid, token = tokens[0]
        r = httpx.post(f"{url}/api/v1/participants/{pid}/demonstrations", timeout=120.0,
                       content=pool[0].model_dump_json(),
                       headers={"Authorization": f"Bearer {token}",
                                "Content-Type": "application/json"})
        if r.status_code != 201:
            raise RuntimeError(f"warm-up stroke: {r.status_code} {r.text[:200]}")
        # the same requests one at a time before the load: what this machine, with whatever
        # else runs on it now, gives a single request (the loaded figures are read against it)
        alone: list[float] = []
        health_alone: list[float] = []
        with httpx.Client(base_url=url, timeout=120.0,
                          headers={"Authorization": f"Bearer {token}"}) as client:
            for j in range(UNLOADED_REQUESTS):
                t0 = time.perf_counter()
                r = client.post(f"/api/v1/participants/{pid}/demonstrations",
                                content=pool[j % len(pool)].model_dump_json(),
                                headers={"Content-Type": "application/json"})
                total = (time.perf_counter() - t0) * 1e3
                alone.append(total - _timings(r.headers.get("server-timing", ""))
                             .get("processing", np.nan))
                t0 = time.perf_counter()
                client.get("/healthz")
                health_alone.append((time.perf_counter() - t0) * 1e3)
        results: list[tuple[float, float, int]] = []
        health: list[float] = []
        lock = threading.Lock()
        start = threading.Barrier(participants + 1)
        done = threading.Event()

        def participant(k: int, pid: int, token: str) -> None:
            headers = {"Authorization": f"Bearer {token}"}
            mine = []
            pauses = np.random.default_rng([seed, k]).exponential(think_s, strokes) \
                if think_s > 0 else np.zeros(strokes)
            with httpx.Client(base_url=url, headers=headers, timeout=120.0) as client:
                start.wait()
                for j in range(strokes):
                    time.sleep(pauses[j])  # the participant drawing: not a wait on the server
                    body = pool[(k * strokes + j) % len(pool)].model_dump_json()
                    t0 = time.perf_counter()
                    r = client.post(f"/api/v1/participants/{pid}/demonstrations",
                                    content=body, headers={"Content-Type": "application/json"})
                    total = (time.perf_counter() - t0) * 1e3
                    timing = ", ".join(r.headers.get(h, "") for h in ("server-timing",
                                                                       "navstudy-timing"))
                    mine.append((total, _timings(timing), r.status_code))
            with lock:
                results.extend(mine)

        def healthz() -> None:
            with httpx.Client(base_url=url, timeout=60.0) as client:
                start.wait()
                while not done.wait(0.1):  # ten probes a second while the load runs
                    t0 = time.perf_counter()
                    client.get("/healthz")
                    health.append((time.perf_counter() - t0) * 1e3)

        threads = [threading.Thread(target=participant, args=(k, pid, tok))
                   for k, (pid, tok) in enumerate(tokens)]
        prober = threading.Thread(target=healthz)
        prober.start()
        t0 = time.perf_counter()
        for t in threads:
            t.start()
        for t in threads:
            t.join()
        wall = time.perf_counter() - t0
        done.set()
        prober.join()
    finally:
        proc.terminate()
        proc.wait(timeout=30)
    total = np.array([r[0] for r in results])
    timing = {k: np.array([r[1].get(k, np.nan) for r in results])
              for k in ("processing", "handler", "app")}
    handler = timing["processing"]
    # where the rest of a request's time went (server side): before and after the route
    # function (guard, routing, dependencies, thread pool hand-offs) and, in it, the lookup and
    # the commit; outside the app: the socket, uvicorn and the client's own threads
    parts = {"outside_app": total - timing["app"],
             "app_around_handler": timing["app"] - timing["handler"],
             "handler_excluding_processing": timing["handler"] - handler}
    return {"stroke_processes": processes, "requests": len(results),
            "errors": sum(1 for r in results if r[2] != 201), "wall_s": round(wall, 2),
            "requests_per_s": round(len(results) / wall, 1),
            "latency_ms": {"p50": _pct(total, 50), "p99": _pct(total, 99)},
            "processing_ms": {"p50": _pct(handler, 50), "p99": _pct(handler, 99)},
            "latency_excluding_processing_ms": {"p50": _pct(total - handler, 50),
                                                "p99": _pct(total - handler, 99)},
            "unloaded_ms": {"requests": len(alone),
                            "latency_excluding_processing_p50": _pct(alone, 50),
                            "healthz_p50": _pct(health_alone, 50)},
            "p99_over_unloaded": {
                "latency_excluding_processing": _ratio(_pct(total - handler, 99),
                                                       _pct(alone, 50)),
                "healthz": _ratio(_pct(health, 99), _pct(health_alone, 50))},
            "excluding_processing_parts_ms": {k: {"p50": _pct(v, 50), "p99": _pct(v, 99)}
                                              for k, v in parts.items()},
            "healthz_ms": {"probes": len(health), "p50": _pct(health, 50),
                           "p99": _pct(health, 99)}}


UNLOADED_REQUESTS = 10  # sequential strokes (and /healthz probes) before the load
TARGET_P99_MS = 50.0  # issue 19 item 14: latency excluding processing, and /healthz


def bench_api(participants: int = 24, strokes: int = 10, think_s: float = 1.0,
              seed: int = 0, baseline: bool = True, processes: int | None = None) -> dict:
    """Run the load and return the figures (latencies in milliseconds).

    Args:
        think_s: mean pause between one participant's submissions (exponential, seeded). A
            person needs many seconds to draw a stroke; (decision) 1 s is a stress load that
            still lets requests interleave as a study would. 0 = back-to-back (closed loop),
            which measures the server's throughput limit instead.
        baseline: first run the same load with processing in the request threads (the
            server before the pool), each run on its own fresh server and database.
        processes: the pool's size (None: the server's default, cores - 1).
    """
    pool = [s for layout in ("corridor", "room") for p in PERSONAS
            for s in persona_strokes(p, layout)]
    runs: dict[str, dict] = {}
    configs = ([("request_threads", 0)] if baseline else []) + [("process_pool", processes)]
    for name, n in configs:
        with tempfile.TemporaryDirectory(prefix="navstudy-bench-") as tmp:
            settings = Settings(data_dir=Path(tmp))
            upgrade(settings.db_url)
            with session_scope(settings.db_url) as db:
                study = create_study(db, name="bench", actor="bench")
                tokens = [(p.id, tok) for p, tok in (
                    create_participant(db, study_id=study.id, actor="bench")
                    for _ in range(participants))]
            runs[name] = _run_load(settings, tokens, pool, processes=n, strokes=strokes,
                                   think_s=think_s, seed=seed)
    after = runs["process_pool"]
    after["stroke_processes"] = after["stroke_processes"] or pool_size(None)
    met = (after["latency_excluding_processing_ms"]["p99"] <= TARGET_P99_MS
           and after["healthz_ms"]["p99"] <= TARGET_P99_MS and after["errors"] == 0)
    return {"benchmark": "api", "participants": participants, "strokes_each": strokes,
            "think_s": think_s, "seed": seed, "cores": os.cpu_count(),
            "target_p99_ms": TARGET_P99_MS, "target_met": met, "runs": runs}
