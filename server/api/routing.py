"""One router per resource; each endpoint's one-line docstring is its OpenAPI summary."""

from __future__ import annotations

import inspect
from collections.abc import Callable
from typing import Any

from fastapi import APIRouter, Depends, Request
from fastapi.routing import APIRoute
from starlette.concurrency import run_in_threadpool

from server.deps import CallerDep, SessionDep
from server.models import Experimenter
from server.services import membership


async def _study_access(request: Request, db: SessionDep, who: CallerDep) -> None:
    """Every REST route: an experimenter reaches a study's records only as its member (or an
    admin); see :mod:`server.services.membership`. Callers without an experimenter token are left
    to the route's own dependencies (401 anonymous, own data only for a participant).

    async, with the membership check in a worker thread only for an experimenter: a
    participant's request (a stroke) makes no extra hop."""
    route = request.scope.get("route")
    if isinstance(who, Experimenter) and route is not None:
        await run_in_threadpool(membership.check_route, db, experimenter=who,
                                method=request.method, path=route.path,
                                params=request.path_params)


StudyAccess = Depends(_study_access)


class DocRoute(APIRoute):
    """A route summarised by the first line of its endpoint's docstring (not its name)."""

    def __init__(self, path: str, endpoint: Callable[..., Any], **kwargs: Any) -> None:
        if not kwargs.get("summary"):
            kwargs["summary"] = (inspect.getdoc(endpoint) or "").partition("\n")[0] or None
        super().__init__(path, endpoint, **kwargs)


def resource_router(prefix: str = "", *, tag: str) -> APIRouter:
    """The router of one resource: its common path prefix and its OpenAPI tag; every route
    checks study membership (:data:`server.deps.StudyAccess`)."""
    return APIRouter(prefix=prefix, tags=[tag], route_class=DocRoute, dependencies=[StudyAccess])
