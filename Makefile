# navstudy: `make test` and `make run` set up whatever is missing, then do their job.
# Set-up is skipped when .venv is up to date with pyproject.toml (a stamp file), so both are
# fast the second time.

PYTHON ?= python3
VENV := .venv
PY := $(VENV)/bin/python
STAMP := $(VENV)/.navstudy-installed
# torch first, pinned: a CPU wheel of exactly this version lies on this machine's disk; letting
# pip resolve torch through the project would fetch a multi-GB CUDA build instead.
TORCH := torch==2.13.0

.PHONY: test run lint setup clean chromium services

setup: $(STAMP) chromium services

# Debian's chromium for the browser tests (Playwright drives it; it never downloads a browser).
# Installed with apt when running as root; elsewhere the browser tests skip with a reason.
chromium:
	@test -x /usr/bin/chromium || { \
		if [ "$$(id -u)" = 0 ]; then \
			apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq chromium; \
		else echo "note: /usr/bin/chromium missing and not root: browser tests will skip"; fi; }

# Debian's PostgreSQL, redis-server and docker-compose for the scale-out tests (a throwaway
# cluster and a redis-server per test session; `docker-compose config` validates the compose
# file). Installed with apt when running as root; elsewhere those tests skip with a reason.
SERVICES_MISSING = $(shell ls /usr/lib/postgresql/*/bin/initdb >/dev/null 2>&1 || echo postgresql; \
	command -v redis-server >/dev/null || echo redis-server; \
	command -v docker-compose >/dev/null || echo docker-compose)
services:
	@test -z "$(strip $(SERVICES_MISSING))" || { \
		if [ "$$(id -u)" = 0 ]; then \
			apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq $(SERVICES_MISSING); \
		else echo "note: $(SERVICES_MISSING) missing and not root: their tests will skip"; fi; }

$(STAMP): pyproject.toml
	test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PY) -c "import torch, sys; sys.exit(torch.__version__.split('+')[0] != '2.13.0')" 2>/dev/null \
		|| $(PY) -m pip install -q $(TORCH)
	$(PY) -m pip install -q -e '.[dev]'
	touch $(STAMP)

lint: $(STAMP)
	$(VENV)/bin/ruff check .

# Two pytest workers (pytest-xdist), whole files per worker so that a module's servers start once:
# much of the suite waits on servers, browsers and subprocesses, so two share the 2 cores well.
test: lint chromium services
	$(PY) -m pytest -n 2 --dist loadfile

# The platform on SQLite in ./var: API + dashboard on 127.0.0.1:8000, one embedded worker, and a
# ready sample study (its experimenter login and invite links are printed). --create-db: the
# first run creates ./var/navstudy.db; without it a missing database is refused.
run: $(STAMP)
	$(VENV)/bin/navstudy serve --sample --create-db --host 127.0.0.1 --port 8000 --workers 1

clean:
	rm -rf $(VENV) var .pytest_cache .ruff_cache
