"""`navstudy serve`: migrate, start the participant scene and N embedded workers, serve the API.

The scene (viser) runs in this process on its own port, beside uvicorn, and uses the same
services and database; it is stopped when the API stops.
"""

from __future__ import annotations

import os
import subprocess
import sys

import uvicorn

from server.app import create_app
from server.migrate import upgrade
from server.scene import ScenePortError, SceneServer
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


def serve(*, host: str, port: int, scene_port: int, workers: int, demo: bool,
          scene_host: str = "127.0.0.1") -> int:
    """Run the API (``host:port``) and the participant scene (``scene_host:scene_port``)."""
    settings = get_settings()
    default_scene = settings.scene_url == "http://127.0.0.1:8080"
    if default_scene and (scene_port != 8080 or scene_host != "127.0.0.1"):
        settings = settings.model_copy(
            update={"scene_url": f"http://{scene_host}:{scene_port}"})
    upgrade(settings.db_url)
    # The scene first: a busy scene port must stop everything before workers start.
    scene = SceneServer(settings, host=scene_host, port=scene_port)
    try:
        scene.start()
    except ScenePortError as err:
        print(f"navstudy serve: {err}", file=sys.stderr, flush=True)
        return 1
    try:
        if demo:
            from server.demo import seed_demo

            info = seed_demo(settings)
            print(f"demo study {info['study_id']}: experimenter login {info['username']} / "
                  f"{info['password']}", flush=True)
            for p in info["participants"]:
                print(f"  {p['code']} ({p['persona']}): {p['invite_url']}", flush=True)
        print(f"navstudy API on http://{host}:{port} (docs: /docs), {workers} worker(s); "
              f"participant scene on {scene.url} (invite links: {settings.scene_url})",
              flush=True)
        procs = start_workers(workers)
        try:
            uvicorn.run(create_app(settings, migrate=False), host=host, port=port,
                        log_level="warning")
        finally:
            stop_workers(procs)
    finally:
        scene.stop()
    return 0
