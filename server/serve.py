"""`navstudy serve`: migrate, start N embedded worker processes, serve the API."""

from __future__ import annotations

import os
import subprocess
import sys

import uvicorn

from server.app import create_app
from server.migrate import upgrade
from server.settings import get_settings


def start_workers(n: int, env: dict[str, str] | None = None) -> list[subprocess.Popen]:
    """``n`` real ``navstudy worker`` processes sharing this process's settings."""
    return [subprocess.Popen([sys.executable, "-m", "server.cli", "worker"],
                             env={**os.environ, **(env or {})}) for _ in range(n)]


def stop_workers(procs: list[subprocess.Popen]) -> None:
    for p in procs:
        p.terminate()
    for p in procs:
        try:
            p.wait(timeout=15)
        except subprocess.TimeoutExpired:
            p.kill()


def serve(*, host: str, port: int, scene_port: int, workers: int, demo: bool) -> int:
    settings = get_settings()
    default_scene = settings.scene_url == "http://127.0.0.1:8080"
    if default_scene and (scene_port != 8080 or host != "127.0.0.1"):
        settings = settings.model_copy(update={"scene_url": f"http://{host}:{scene_port}"})
    upgrade(settings.db_url)
    if demo:
        from server.demo import seed_demo

        info = seed_demo(settings)
        print(f"demo study {info['study_id']}: experimenter login {info['username']} / "
              f"{info['password']}", flush=True)
        for p in info["participants"]:
            print(f"  {p['code']} ({p['persona']}): {p['invite_url']}", flush=True)
    print(f"navstudy API on http://{host}:{port} (docs: /docs), {workers} worker(s); the "
          f"participant scene (port {scene_port}) is not part of this build yet", flush=True)
    procs = start_workers(workers)
    try:
        uvicorn.run(create_app(settings, migrate=False), host=host, port=port,
                    log_level="warning")
    finally:
        stop_workers(procs)
    return 0
