"""Real navstudy processes for the server's multi-process tests: API server, workers, CLI.

Every process gets ``NAVSTUDY_DATA_DIR=<the test's data dir>`` (and no other ``NAVSTUDY_*``
variable of the developer's shell), writes its output to a log file in that directory, and is
stopped by :meth:`Proc.stop` (SIGTERM, then SIGKILL). Waits are bounded and, on failure, say what
was awaited and show the tail of every process's log.
"""

from __future__ import annotations

import contextlib
import functools
import os
import signal
import socket
import subprocess
import sys
import time
from collections.abc import Callable, Iterator, Sequence
from pathlib import Path
from typing import TypeVar

import httpx

REPO = Path(__file__).resolve().parents[2]
T = TypeVar("T")

# A training budget small enough for a 2-core box: 200 pre-fill steps, epochs of 100
# interactions (20 updates), 2 evaluation episodes, 3 x 32 networks, a checkpoint every epoch.
TINY = {"epochs": 3, "steps_per_epoch": 100, "prefill_steps": 200, "num_envs": 10,
        "eval_episodes": 2, "hidden": [32, 32, 32], "checkpoint_every": 1, "threads": 1}
ROOM_OBS = 4 + 2 * 5  # observation size in the room layout: 4 human/goal values + 5 obstacles x 2
TERMINAL = ("succeeded", "failed", "cancelled")


@functools.cache
def room_strokes() -> tuple:
    """The front-curve persona's strokes in the room layout (drawn once per session, ~2 s)."""
    from demos.personas import persona_strokes

    return tuple(persona_strokes("front-curve", "room"))


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def env_for(data_dir: Path, extra: dict[str, str] | None = None) -> dict[str, str]:
    """The data dir, plus ``extra`` (say ``NAVSTUDY_DATABASE_URL`` and ``NAVSTUDY_REDIS_URL``)."""
    env = {k: v for k, v in os.environ.items() if not k.startswith("NAVSTUDY_")}
    env.update(NAVSTUDY_DATA_DIR=str(data_dir), PYTHONUNBUFFERED="1", OMP_NUM_THREADS="1")
    env.update(extra or {})
    return env


class Proc:
    """A navstudy subprocess with its output in ``<data_dir>/<name>.log``."""

    def __init__(self, name: str, args: Sequence[str], data_dir: Path,
                 env: dict[str, str] | None = None) -> None:
        self.name = name
        data_dir.mkdir(parents=True, exist_ok=True)
        self.log_path = data_dir / f"{name}.log"
        with open(self.log_path, "wb") as log:
            self.popen = subprocess.Popen([sys.executable, "-m", "server.cli", *args], cwd=REPO,
                                          env=env_for(data_dir, env), stdout=log,
                                          stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL)

    @property
    def pid(self) -> int:
        return self.popen.pid

    def alive(self) -> bool:
        return self.popen.poll() is None

    def log_tail(self, chars: int = 2500) -> str:
        try:
            text = self.log_path.read_text(errors="replace")
        except OSError:
            return "(no log)"
        return text[-chars:]

    def describe(self) -> str:
        rc = self.popen.poll()
        state = "running" if rc is None else f"exited with {rc}"
        return f"--- {self.name} (pid {self.pid}, {state}); log tail:\n{self.log_tail()}"

    def kill9(self) -> None:
        """SIGKILL, then reap it (an unreaped zombie would still look alive to ``kill -0``)."""
        os.kill(self.pid, signal.SIGKILL)
        self.popen.wait(timeout=30)

    def stop(self) -> None:
        if self.popen.poll() is None:
            self.popen.terminate()
            try:
                self.popen.wait(timeout=15)
            except subprocess.TimeoutExpired:
                self.popen.kill()
                self.popen.wait(timeout=15)


@contextlib.contextmanager
def running(*procs: Proc) -> Iterator[None]:
    """Stop the processes however the block ends."""
    try:
        yield
    finally:
        for p in procs:
            p.stop()


def wait_for(predicate: Callable[[], T], *, timeout: float, what: str, interval: float = 0.25,
             procs: Sequence[Proc] = ()) -> T:
    """Poll ``predicate`` until it returns something truthy; fail clearly after ``timeout``.

    Fails at once if one of ``procs`` exits while waiting.
    """
    deadline = time.monotonic() + timeout
    last: object = None
    while True:
        last = predicate()
        if last:
            return last
        dead = [p for p in procs if not p.alive()]
        if dead or time.monotonic() > deadline:
            why = f"{dead[0].name} exited" if dead else f"timed out after {timeout:.0f} s"
            logs = "\n".join(p.describe() for p in procs)
            raise AssertionError(f"{why} waiting for {what}; last value: {last!r}\n{logs}")
        time.sleep(interval)


class Server(Proc):
    """``navstudy serve`` with the API and the scene on free ports, and no embedded worker
    unless asked; ``url`` is the API's base URL."""

    def __init__(self, data_dir: Path, name: str = "server", workers: int = 0) -> None:
        self.port = free_port()
        self.scene_port = free_port()
        while self.scene_port == self.port:
            self.scene_port = free_port()
        self.base = f"http://127.0.0.1:{self.port}"
        self.url = f"{self.base}/api/v1"
        super().__init__(name, ["serve", "--port", str(self.port), "--scene-port",
                                str(self.scene_port), "--workers", str(workers),
                                "--create-db"], data_dir)  # a fresh data dir: a new database

    def healthy(self) -> bool:
        try:
            return httpx.get(f"{self.base}/healthz", timeout=2).status_code == 200
        except httpx.HTTPError:
            return False

    def wait_ready(self, timeout: float = 60) -> Server:
        try:
            wait_for(self.healthy, timeout=timeout, what=f"{self.name} /healthz", procs=[self])
        except BaseException:
            self.stop()
            raise
        return self


def start_server(data_dir: Path, name: str = "server", workers: int = 0) -> Server:
    return Server(data_dir, name, workers).wait_ready()


def start_worker(data_dir: Path, name: str = "worker",
                 env: dict[str, str] | None = None) -> Proc:
    return Proc(name, ["worker", "--threads", "1"], data_dir, env)


def run_cli(data_dir: Path, *args: str, timeout: float = 120) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "server.cli", *args], cwd=REPO,
                          env=env_for(data_dir), capture_output=True, text=True,
                          timeout=timeout, stdin=subprocess.DEVNULL)


def bearer(token: str) -> dict[str, str]:
    return {"Authorization": f"Bearer {token}"}
