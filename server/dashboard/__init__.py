"""The experimenter dashboard at ``/``: server-rendered pages (Jinja2) with htmx for live parts.

No build step and no CDN: htmx is vendored (``static/htmx.min.js``, pinned, with its licence).
Pages sign in with a cookie session (:mod:`.auth`); the REST API keeps Bearer tokens. Every page
and action goes through the same membership rules as REST (:mod:`server.services.membership`).
"""

from __future__ import annotations

from pathlib import Path

from fastapi import FastAPI, Request
from fastapi.responses import HTMLResponse, RedirectResponse, Response
from fastapi.staticfiles import StaticFiles

from server.dashboard import evaluation, participant, realrobot, results, studies
from server.dashboard.auth import LoginRequired, login_redirect
from server.dashboard.render import render
from server.errors import AppError

STATIC = Path(__file__).parent / "static"
ROUTERS = (studies.router, participant.router, evaluation.router, realrobot.router,
           results.router)


def _is_page(request: Request) -> bool:
    return not request.url.path.startswith(("/api/", "/docs", "/redoc", "/openapi"))


def mount(app: FastAPI) -> None:
    """Serve the dashboard's pages and static files from ``app``."""
    for r in ROUTERS:
        app.include_router(r)
    app.mount("/assets", StaticFiles(directory=STATIC), name="dashboard-assets")
    json_handler = app.exception_handlers.get(AppError)

    async def login_required(request: Request, exc: LoginRequired) -> Response:
        if request.headers.get("HX-Request"):  # htmx follows this header to the sign-in page
            return Response(status_code=401, headers={"HX-Redirect": login_redirect(request)})
        if request.method == "GET":
            return RedirectResponse(login_redirect(request), status_code=303)
        return HTMLResponse(render(request, "error.html", message=exc.message, status=401),
                            status_code=401)

    async def app_error(request: Request, exc: AppError) -> Response:
        if not _is_page(request) and json_handler is not None:
            return await json_handler(request, exc)
        html = render(request, "error.html", message=exc.message, status=exc.status_code)
        return HTMLResponse(html, status_code=exc.status_code)

    app.add_exception_handler(LoginRequired, login_required)
    app.add_exception_handler(AppError, app_error)


__all__ = ["mount", "ROUTERS"]
