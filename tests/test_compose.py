"""The container topology: ``docker-compose config`` (Debian's docker-compose, no engine needed)
validates docker-compose.yml and resolves it; the resolved services are checked here, and the
Dockerfile's essentials (CPU torch 2.13.0, a non-root user). The same topology runs without
containers in tests/server/test_redis_workers.py."""

from __future__ import annotations

import re
import shutil
import subprocess
from pathlib import Path

import pytest
import yaml

ROOT = Path(__file__).resolve().parent.parent


@pytest.fixture(scope="module")
def compose() -> dict:
    binary = shutil.which("docker-compose")
    if binary is None:
        pytest.skip("docker-compose is not installed (Debian package docker-compose; "
                    "`make test` installs it when run as root)")
    out = subprocess.run([binary, "--profile", "gpu", "config"], cwd=ROOT,
                         capture_output=True, text=True, timeout=60)
    assert out.returncode == 0, out.stderr
    return yaml.safe_load(out.stdout)


def test_compose_has_the_four_services_and_a_gpu_profile(compose: dict) -> None:
    services = compose["services"]
    assert {"api", "worker", "redis", "postgres", "worker-gpu"} <= set(services)
    assert services["worker-gpu"]["profiles"] == ["gpu"]
    devices = services["worker-gpu"]["deploy"]["resources"]["reservations"]["devices"]
    assert devices[0]["capabilities"] == ["gpu"]
    # the worker scales: no fixed container name or host port of its own
    assert "container_name" not in services["worker"] and "ports" not in services["worker"]


def test_api_has_no_embedded_workers_and_a_liveness_check(compose: dict) -> None:
    api = compose["services"]["api"]
    cmd = api["command"]
    assert cmd[:2] == ["navstudy", "serve"]
    assert cmd[cmd.index("--workers") + 1] == "0"
    assert cmd[cmd.index("--host") + 1] == "0.0.0.0"
    assert cmd[cmd.index("--scene-host") + 1] == "0.0.0.0"
    assert "/healthz" in " ".join(api["healthcheck"]["test"])
    assert compose["services"]["worker"]["command"][:2] == ["navstudy", "worker"]


def test_every_service_has_a_healthcheck_and_waits_for_healthy_ones(compose: dict) -> None:
    services = compose["services"]
    for name, service in services.items():
        assert service.get("healthcheck", {}).get("test"), f"{name} has no healthcheck"
    for name in ("api",):
        deps = services[name]["depends_on"]
        assert deps["postgres"]["condition"] == deps["redis"]["condition"] == "service_healthy"


def test_configuration_through_navstudy_variables(compose: dict) -> None:
    for name in ("api", "worker", "worker-gpu"):
        env = compose["services"][name]["environment"]
        assert env["NAVSTUDY_DATABASE_URL"].startswith("postgresql+psycopg://navstudy:")
        assert env["NAVSTUDY_DATABASE_URL"].endswith("@postgres:5432/navstudy")
        assert env["NAVSTUDY_REDIS_URL"] == "redis://redis:6379/0"
        assert env["NAVSTUDY_DATA_DIR"] == "/data"
    # workers share no filesystem: no volume on the worker services
    assert "volumes" not in compose["services"]["worker"]


def test_named_volumes_hold_the_database_and_the_queue(compose: dict) -> None:
    assert {"pgdata", "redisdata", "apidata"} <= set(compose["volumes"])
    mounts = {name: [str(v.get("source") if isinstance(v, dict) else v).split(":")[0]
                     for v in s.get("volumes", [])]
              for name, s in compose["services"].items()}
    assert "pgdata" in mounts["postgres"] and "redisdata" in mounts["redis"]


def test_dockerfile_cpu_torch_and_a_non_root_user() -> None:
    text = (ROOT / "Dockerfile").read_text()
    assert "torch==2.13.0" in text
    assert re.search(r"^ARG TORCH_INDEX=https://download\.pytorch\.org/whl/cpu$", text, re.M)
    users = re.findall(r"^USER (\S+)$", text, re.M)
    assert users and users[-1] not in ("root", "0")
    assert 'pip install -e ".[postgres,redis]"' in text
