"""The FastAPI application: API under /api/v1, OpenAPI at /docs, a dashboard page at /."""

from __future__ import annotations

import gc
from collections.abc import AsyncIterator
from contextlib import asynccontextmanager
from pathlib import Path

from fastapi import FastAPI
from fastapi.responses import HTMLResponse, JSONResponse
from fastapi.staticfiles import StaticFiles
from starlette.concurrency import run_in_threadpool

from server.api import router
from server.dashboard import mount as mount_dashboard
from server.db import WalCheckpointer, sqlite_file
from server.errors import install_handlers
from server.guards import RequestGuard
from server.migrate import upgrade
from server.openapi import HEALTH_RESPONSES, document_errors
from server.services import health
from server.settings import Settings, get_settings

STATIC = Path(__file__).resolve().parent / "static"


def create_app(settings: Settings | None = None, *, migrate: bool = True) -> FastAPI:
    """Build the app for ``settings`` (migrating the database to head first)."""
    settings = settings or get_settings()
    settings.data_dir.mkdir(parents=True, exist_ok=True)
    if migrate:
        upgrade(settings.db_url)
    @asynccontextmanager
    async def lifespan(_app: FastAPI) -> AsyncIterator[None]:
        # a SQLite file's WAL is checkpointed by a thread, not by the request that commits
        # (server.db.WalCheckpointer)
        checkpointer = (WalCheckpointer(settings.db_url).start()
                        if sqlite_file(settings.db_url) else None)
        # (decision) what start-up built (about 300 000 objects: the app, its routes, the
        # modules) is moved out of the cyclic garbage collector's reach for the server's life,
        # so a full collection no longer walks it: those took 30-300 ms on this machine, with
        # every request stopped (the bench's outliers; docs/decisions/stroke-latency.md step 8).
        # Objects freed by their reference count go as before; the freeze ends with the app.
        gc.freeze()
        try:
            yield
        finally:
            gc.unfreeze()
            if checkpointer is not None:
                await run_in_threadpool(checkpointer.stop)

    # /docs and /redoc are our own pages on vendored assets (they work offline)
    app = FastAPI(title="navstudy", version="0.1.0", docs_url=None, redoc_url=None,
                  lifespan=lifespan,
                  description="Personalised robot-navigation user studies: studies, "
                              "participants, demonstrations, training, policies, surveys.")
    app.state.settings = settings
    install_handlers(app)
    # (decision) the health routes come first: FastAPI matches a request against the routes
    # in order, and /healthz, probed often and under load, was the last of about a hundred
    # (matching them was a third of its time; issue 19 item 14)
    @app.get("/healthz", tags=["health"], responses=HEALTH_RESPONSES)
    async def healthz() -> JSONResponse:
        """Liveness: 503 only when the database file was deleted or replaced under the server."""
        # (decision) on the event loop, not in a worker thread: the check is one stat() of a
        # local file, and under load every worker thread can be busy, which made /healthz wait
        # behind the strokes (issue 19 item 14)
        report = health.liveness(settings)
        return JSONResponse(report, status_code=200 if report["ok"] else 503)

    @app.get("/readyz", tags=["health"], responses=HEALTH_RESPONSES)
    async def readyz() -> JSONResponse:
        """Readiness: the database takes a write, the queue answers, the disk has room."""
        report = await run_in_threadpool(health.readiness, settings)
        return JSONResponse(report, status_code=200 if report["ok"] else 503)

    app.include_router(router)
    app.add_middleware(RequestGuard, settings=settings)
    app.mount("/static", StaticFiles(directory=STATIC), name="static")

    mount_dashboard(app)  # the experimenter dashboard at / (its pages and /assets)

    @app.get("/docs", response_class=HTMLResponse, include_in_schema=False)
    def docs() -> str:
        return ("<!doctype html><html><head><meta charset='utf-8'><title>navstudy API</title>"
                "<link rel='stylesheet' href='/static/swagger-ui/swagger-ui.css'></head><body>"
                "<div id='swagger-ui'></div>"
                "<script src='/static/swagger-ui/swagger-ui-bundle.js'></script>"
                "<script src='/static/docs-init.js'></script></body></html>")

    @app.get("/redoc", response_class=HTMLResponse, include_in_schema=False)
    def redoc() -> str:
        return ("<!doctype html><html><head><meta charset='utf-8'><title>navstudy API</title>"
                "</head><body><div id='redoc'></div>"
                "<script src='/static/redoc/redoc.standalone.js'></script>"
                "<script src='/static/redoc-init.js'></script></body></html>")

    document_errors(app)
    return app
