"""REST API under /api/v1, one router per resource. Routers translate HTTP only.

These paths are a contract outside tools rely on (see the README).
"""

from __future__ import annotations

from fastapi import APIRouter

from server.api import (
    analysis,
    auth,
    demonstrations,
    episodes,
    evaluation,
    layouts,
    participants,
    policies,
    sessions,
    studies,
    surveys,
    training,
)

RESOURCES = (auth, studies, participants, sessions, layouts, surveys, demonstrations, training,
             policies, episodes, analysis, evaluation)
router = APIRouter(prefix="/api/v1")
for _resource in RESOURCES:
    router.include_router(_resource.router)

__all__ = ["RESOURCES", "router"]
