"""`navstudy serve` runs the participant scene in the same process as the API.

Real processes on free ports with their own data dir: the scene answers on ``--scene-port``
(127.0.0.1), stops with the API, and a busy scene port stops ``serve`` with a clear message
instead of viser silently moving to the next port.
"""

from __future__ import annotations

import socket
import subprocess
import sys
from pathlib import Path

import httpx

from tests.server._procs import REPO, Proc, env_for, free_port, running, wait_for


def _get(url: str) -> int:
    try:
        return httpx.get(url, timeout=2).status_code
    except httpx.HTTPError:
        return 0


def test_serve_starts_and_stops_the_scene_beside_the_api(tmp_path: Path) -> None:
    port, scene_port = free_port(), free_port()
    proc = Proc("serve", ["serve", "--port", str(port), "--scene-port", str(scene_port),
                          "--workers", "0", "--create-db"], tmp_path)  # a fresh data dir
    with running(proc):
        wait_for(lambda: _get(f"http://127.0.0.1:{port}/healthz") == 200, timeout=90,
                 what="the API", procs=[proc])
        wait_for(lambda: _get(f"http://127.0.0.1:{scene_port}/") == 200, timeout=30,
                 what="the scene", procs=[proc])
        page = httpx.get(f"http://127.0.0.1:{scene_port}/", timeout=5).text
        assert "<html" in page.lower()  # viser's client
        assert f"participant scene on http://127.0.0.1:{scene_port}" in proc.log_tail()
    assert proc.popen.returncode is not None
    assert _get(f"http://127.0.0.1:{scene_port}/") == 0  # stopped with the process


def test_busy_scene_port_fails_clearly(tmp_path: Path) -> None:
    with socket.socket() as busy:
        busy.bind(("127.0.0.1", 0))
        busy.listen()
        scene_port = busy.getsockname()[1]
        r = subprocess.run([sys.executable, "-m", "server.cli", "serve", "--port",
                            str(free_port()), "--scene-port", str(scene_port), "--workers", "0",
                            "--create-db"],  # past the missing-database check, to the port
                           cwd=REPO, env=env_for(tmp_path), capture_output=True, text=True,
                           timeout=120)
    assert r.returncode == 1, r.stdout + r.stderr
    assert f"scene port {scene_port} on 127.0.0.1 is already in use" in r.stderr
    assert "navstudy API on" not in r.stdout  # nothing else was started
