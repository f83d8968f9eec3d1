"""Jinja2 rendering for the dashboard (autoescaped; templates in ``templates/``)."""

from __future__ import annotations

from pathlib import Path
from typing import Any

from fastapi import Request
from fastapi.responses import HTMLResponse
from jinja2 import Environment, FileSystemLoader, select_autoescape

from server.dashboard.auth import CSRF_FIELD
from server.dashboard.overview import fidelity_badge

TEMPLATES = Path(__file__).parent / "templates"
_env = Environment(loader=FileSystemLoader(TEMPLATES), autoescape=select_autoescape(),
                   trim_blocks=True, lstrip_blocks=True)


def _duration(seconds: float | None) -> str:
    if seconds is None:
        return "–"
    s = int(round(seconds))
    return f"{s // 3600}h {s % 3600 // 60:02d}m" if s >= 3600 else f"{s // 60}m {s % 60:02d}s"


def _pct(x: float | None) -> str:
    return "–" if x is None else f"{100 * x:.0f} %"


_env.filters["duration"] = _duration
_env.filters["pct"] = _pct
_env.filters["badge"] = fidelity_badge


def render(request: Request, template: str, **ctx: Any) -> str:
    viewer = ctx.get("viewer")
    return _env.get_template(template).render(request=request, csrf_field=CSRF_FIELD,
                                              csrf=viewer.csrf if viewer else "", **ctx)


def page(request: Request, template: str, status_code: int = 200, **ctx: Any) -> HTMLResponse:
    # pages show invite links and participants' data: no browser or proxy cache keeps them
    return HTMLResponse(render(request, template, **ctx), status_code=status_code,
                        headers={"Cache-Control": "no-store"})
