"""Real services for tests: a throwaway PostgreSQL cluster and a redis-server, each in a temp dir
on a free port, stopped at the end. Nothing is mocked; where the server binaries are not
installed the tests that need them skip, saying so (``make test`` installs both as root)."""

from __future__ import annotations

import glob
import itertools
import os
import pwd
import shutil
import signal
import socket
import subprocess
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path

import pytest

DATABASES = ("sqlite", "postgres")  # the back-ends the server tests run on
PG_MISSING = ("PostgreSQL is not installed (Debian package postgresql; `make test` installs it "
              "when run as root)")
REDIS_MISSING = ("redis-server is not installed (Debian package redis-server; `make test` "
                 "installs it when run as root)")


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def pg_bin(name: str) -> str | None:
    """A PostgreSQL server binary: Debian keeps them off PATH, in /usr/lib/postgresql/N/bin."""
    for path in sorted(glob.glob(f"/usr/lib/postgresql/*/bin/{name}"), reverse=True):
        return path
    return shutil.which(name)


def _as_postgres() -> list[str]:
    """initdb refuses to run as root: as root, run the server as the package's postgres user."""
    if os.geteuid() != 0:
        return []
    try:
        pwd.getpwnam("postgres")
    except KeyError:
        pytest.skip("running as root, but there is no postgres user to run the cluster as")
    return ["runuser", "-u", "postgres", "--"]


def pg_dump(url: str) -> str:
    """``pg_dump`` of the database at a test cluster's ``url``, as SQL text (every row)."""
    from sqlalchemy.engine import make_url

    u = make_url(url)
    out = subprocess.run([pg_bin("pg_dump"), "-h", u.host, "-p", str(u.port), "-U", u.username,
                          "--inserts", u.database], check=True, capture_output=True, text=True)
    return out.stdout


@dataclass
class PgCluster:
    """A PostgreSQL cluster of its own (``initdb`` + ``pg_ctl``); user ``navstudy``, trust."""

    root: Path
    port: int = field(default_factory=free_port)
    _names: itertools.count = field(default_factory=itertools.count)

    @classmethod
    def start(cls) -> PgCluster:
        initdb, pg_ctl = pg_bin("initdb"), pg_bin("pg_ctl")
        if initdb is None or pg_ctl is None:
            pytest.skip(PG_MISSING)
        # not under pytest's tmp dirs: those are mode 0700 to root, unreadable by postgres
        root = Path(tempfile.mkdtemp(prefix="navstudy-pg-"))
        run_as = _as_postgres()
        if run_as:
            shutil.chown(root, "postgres", "postgres")
        cluster = cls(root)
        subprocess.run([*run_as, initdb, "-D", str(root / "data"), "-A", "trust", "-U",
                        "navstudy", "-E", "UTF8", "--no-sync"],
                       check=True, capture_output=True)
        # fsync off: a test cluster is thrown away (about 3x faster DDL on a busy disk)
        opts = (f"-p {cluster.port} -k {root} -c listen_addresses=127.0.0.1 -c fsync=off "
                "-c synchronous_commit=off -c full_page_writes=off -c max_connections=400")
        subprocess.run([*run_as, pg_ctl, "-D", str(root / "data"), "-o", opts,
                        "-l", str(root / "server.log"), "-w", "start"],
                       check=True, capture_output=True)
        return cluster

    def url(self, dbname: str = "postgres") -> str:
        return f"postgresql+psycopg://navstudy@127.0.0.1:{self.port}/{dbname}"

    def create_database(self, template: str | None = None) -> str:
        """A new empty database (or a copy of ``template``); returns its URL."""
        import psycopg

        name = f"t{next(self._names)}"
        with psycopg.connect(f"host=127.0.0.1 port={self.port} user=navstudy dbname=postgres",
                             autocommit=True) as conn:
            conn.execute(f'CREATE DATABASE "{name}"'
                         + (f' TEMPLATE "{template}"' if template else ""))
        return self.url(name)

    def stop(self) -> None:
        subprocess.run([*_as_postgres(), pg_bin("pg_ctl"), "-D", str(self.root / "data"),
                        "-m", "immediate", "stop"], capture_output=True)
        shutil.rmtree(self.root, ignore_errors=True)


@dataclass
class RedisServer:
    """A redis-server of its own on a free port, nothing persisted."""

    root: Path
    proc: subprocess.Popen
    port: int

    @classmethod
    def start(cls, root: Path) -> RedisServer:
        binary = shutil.which("redis-server")
        if binary is None:
            pytest.skip(REDIS_MISSING)
        root.mkdir(parents=True, exist_ok=True)
        port = free_port()
        proc = subprocess.Popen([binary, "--port", str(port), "--bind", "127.0.0.1",
                                 "--save", "", "--appendonly", "no", "--dir", str(root)],
                                stdout=open(root / "redis.log", "wb"),
                                stderr=subprocess.STDOUT)
        server = cls(root, proc, port)
        deadline = time.monotonic() + 30
        while True:  # redis answers PING within about 0.5 s of starting
            try:
                with socket.create_connection(("127.0.0.1", port), timeout=1) as s:
                    s.sendall(b"PING\r\n")
                    if s.recv(16).startswith(b"+PONG"):
                        return server
            except OSError:
                pass
            if proc.poll() is not None or time.monotonic() > deadline:
                log = (root / "redis.log").read_text()
                raise RuntimeError(f"redis-server did not start: {log}")
            time.sleep(0.05)

    @property
    def url(self) -> str:
        return f"redis://127.0.0.1:{self.port}/0"

    def stop(self) -> None:
        if self.proc.poll() is None:
            self.proc.send_signal(signal.SIGTERM)
            self.proc.wait(timeout=30)
