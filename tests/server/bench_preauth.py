"""Measure issue 19 item 2: the time an anonymous 50 MB stroke body takes to get its 401, how
long /healthz waits meanwhile, and how much memory the server grows.

Run: ``.venv/bin/python -m tests.server.bench_preauth`` (prints one JSON line). To measure an
older checkout, run this file with that checkout first on ``PYTHONPATH``; it uses only what
every version has (``create_app``, ``Settings``).
"""

from __future__ import annotations

import json
import socket
import statistics
import sys
import tempfile
import threading
import time
from pathlib import Path

import psutil
import uvicorn

from server.app import create_app
from server.settings import Settings

MB = 2**20


def _body(size: int) -> bytes:
    point = b"[1.2345678901,2.3456789012,0.2],"
    n = size // len(point)
    return b'{"layout": "room", "scenario": 0, "points": [' + point * (n - 1) + point[:-1] + b"]}"


def _post(port: int, body: bytes) -> tuple[int, float]:
    """Send the whole body (as an attacker would) and time the answer's status line."""
    t0 = time.perf_counter()
    with socket.create_connection(("127.0.0.1", port), timeout=120) as sock:
        sock.sendall(b"POST /api/v1/participants/1/demonstrations HTTP/1.1\r\nHost: x\r\n"
                     b"Content-Type: application/json\r\nContent-Length: "
                     + str(len(body)).encode() + b"\r\n\r\n")

        def send_body() -> None:
            try:
                sock.sendall(body)
            except OSError:
                pass  # the server answered and closed without reading it: that is the point

        sender = threading.Thread(target=send_body, daemon=True)
        sender.start()
        status = int(sock.recv(4096).split(b" ")[1])
        took = time.perf_counter() - t0
        sock.shutdown(socket.SHUT_RDWR)
        sender.join()
    return status, took


def _healthz(port: int) -> float:
    t0 = time.perf_counter()
    with socket.create_connection(("127.0.0.1", port), timeout=120) as sock:
        sock.sendall(b"GET /healthz HTTP/1.1\r\nHost: x\r\nConnection: close\r\n\r\n")
        while sock.recv(4096):
            pass
    return time.perf_counter() - t0


def main() -> None:
    size = int(float(sys.argv[1]) * MB) if len(sys.argv) > 1 else 50 * MB
    with tempfile.TemporaryDirectory() as tmp:
        app = create_app(Settings(data_dir=Path(tmp), database_url=None, redis_url=None))
        server = uvicorn.Server(uvicorn.Config(app, host="127.0.0.1", port=0,
                                               log_level="error", lifespan="off"))
        thread = threading.Thread(target=server.run, daemon=True)
        thread.start()
        while not server.started:
            thread.join(0.01)
        port = server.servers[0].sockets[0].getsockname()[1]
        body = _body(size)
        _healthz(port)  # the first request builds the app's middleware stack: not measured
        _post(port, b"{}")
        proc = psutil.Process()
        rss0 = proc.memory_info().rss
        peak = [rss0]
        health: list[float] = []
        done = threading.Event()

        def probe() -> None:
            while not done.is_set():
                health.append(_healthz(port))
                peak[0] = max(peak[0], proc.memory_info().rss)
                done.wait(0.05)

        prober = threading.Thread(target=probe, daemon=True)
        prober.start()
        status, took = _post(port, body)
        done.set()
        prober.join()
        server.should_exit = True
        thread.join(10)
    print(json.dumps({"body_mb": round(len(body) / MB, 1), "status": status,
                      "answer_s": round(took, 3),
                      "healthz_ms": {"n": len(health),
                                     "median": round(statistics.median(health) * 1e3, 1),
                                     "max": round(max(health) * 1e3, 1)},
                      "rss_growth_mb": round((peak[0] - rss0) / MB)}))


if __name__ == "__main__":
    main()
