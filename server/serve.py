"""`navstudy serve`: migrate, start the participant scene and N embedded workers, serve the API.

The scene (viser) runs in this process on its own port, beside uvicorn, and uses the same
services and database; it is stopped when the API stops.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import threading

import uvicorn

from server.app import create_app
from server.migrate import upgrade
from server.scene import ScenePortError, SceneServer
from server.settings import get_settings
from server.startup import MissingDatabase, require_database
from server.worker import DATABASE_GONE


def _die_with_parent() -> None:
    """In the child, before exec: get SIGKILL when serve dies, however it dies (Linux).

    An embedded worker must not outlive its serve process (it would hold a job and a core
    forever); its job is not lost, the next worker resumes it from the checkpoint.
    """
    try:
        import ctypes

        ctypes.CDLL("libc.so.6", use_errno=True).prctl(1, signal.SIGKILL)  # PR_SET_PDEATHSIG
    except (OSError, AttributeError):
        pass  # not Linux: workers are still stopped by serve's normal shutdown


class WorkerPool:
    """``n`` real ``navstudy worker`` processes, restarted when one dies.

    A worker that crashes or is killed (say by the out-of-memory killer) is reaped and replaced
    within a few seconds; the replacement re-enqueues the job it was running, which resumes from
    its last checkpoint.
    """

    def __init__(self, n: int, env: dict[str, str] | None = None, check_every: float = 2.0):
        self.n, self.env, self.check_every = n, {**os.environ, **(env or {})}, check_every
        self.procs: list[subprocess.Popen] = []
        self._gone: list[subprocess.Popen] = []
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._supervise, name="workers", daemon=True)

    def _spawn(self) -> subprocess.Popen:
        return subprocess.Popen([sys.executable, "-m", "server.cli", "worker"], env=self.env,
                                preexec_fn=_die_with_parent)

    def start(self) -> WorkerPool:
        self.procs = [self._spawn() for _ in range(self.n)]
        if self.n:
            self._thread.start()
        return self

    def _supervise(self) -> None:
        while not self._stop.wait(self.check_every):
            for i, p in enumerate(self.procs):
                if p.poll() == DATABASE_GONE:  # a new one would be refused: say so once
                    if p not in self._gone:
                        self._gone.append(p)
                        print(f"navstudy serve: worker {p.pid} stopped because the database "
                              "file was deleted or replaced; not restarting it",
                              file=sys.stderr, flush=True)
                    continue
                if p.poll() is not None and not self._stop.is_set():  # poll() reaps it
                    print(f"navstudy serve: worker {p.pid} exited ({p.returncode}); "
                          "starting a new one", file=sys.stderr, flush=True)
                    self.procs[i] = self._spawn()

    def stop(self) -> None:
        self._stop.set()
        for p in self.procs:
            p.terminate()
        for p in self.procs:
            try:
                p.wait(timeout=15)
            except subprocess.TimeoutExpired:
                p.kill()
                p.wait()


def _lan_address() -> str:
    """This machine's address on its default route (no packet is sent), else its hostname."""
    import socket

    try:
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
            s.connect(("192.0.2.1", 9))  # TEST-NET-1: only picks the outgoing interface
            return s.getsockname()[0]
    except OSError:
        return socket.gethostname()


def serve(*, host: str, port: int, scene_port: int, workers: int, sample: bool,
          scene_host: str = "127.0.0.1", create_db: bool = False) -> int:
    """Run the API (``host:port``) and the participant scene (``scene_host:scene_port``).

    A missing database is refused unless ``create_db`` (or ``NAVSTUDY_CREATE_DB``) is set.
    """
    settings = get_settings()
    try:
        require_database(settings.db_url, create=create_db or settings.create_db)
    except MissingDatabase as err:
        print(f"navstudy serve: {err}", file=sys.stderr, flush=True)
        return 1
    default_scene = settings.scene_url == "http://127.0.0.1:8080"
    if default_scene and (scene_port != 8080 or scene_host != "127.0.0.1"):
        # Invite links must name an address a second device (a lab tablet) can open: for a
        # scene on every interface, this machine's LAN address. Behind a reverse proxy, set
        # NAVSTUDY_SCENE_URL to its public base URL instead (docs/participant-scene.md).
        link_host = _lan_address() if scene_host in ("0.0.0.0", "::") else scene_host
        settings = settings.model_copy(
            update={"scene_url": f"http://{link_host}:{scene_port}"})
    upgrade(settings.db_url)
    # The scene first: a busy scene port must stop everything before workers start.
    scene = SceneServer(settings, host=scene_host, port=scene_port)
    try:
        scene.start()
    except ScenePortError as err:
        print(f"navstudy serve: {err}", file=sys.stderr, flush=True)
        return 1
    try:
        if sample:
            from server.sample import seed_sample, write_login

            info = seed_sample(settings)
            login = write_login(settings, info)
            print(f"sample study {info['study_id']}: experimenter login {info['username']}, "
                  f"password in {login} (readable by you only)", flush=True)
            for p in info["participants"]:
                print(f"  {p['code']} ({p['persona']}): {p['invite_url']}", flush=True)
            f = info["fresh"]
            print(f"  try it yourself, study {f['study_id']} {f['code']} ({f['persona']}): "
                  f"{f['invite_url']}", flush=True)
        print(f"navstudy API on http://{host}:{port} (docs: /docs), {workers} worker(s); "
              f"participant scene on {scene.url} (invite links: {settings.scene_url})",
              flush=True)
        pool = WorkerPool(workers).start()
        try:
            uvicorn.run(create_app(settings, migrate=False), host=host, port=port,
                        log_level="warning")
        finally:
            pool.stop()
    finally:
        scene.stop()
    return 0
