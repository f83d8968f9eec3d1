"""Demonstrations: drawn strokes, processed into transitions when submitted."""

from __future__ import annotations

import time

from fastapi import Response

from server.api.routing import resource_router
from server.deps import PrincipalDep, SessionDep, SettingsDep, owned
from server.schemas import DemoPatch, DemoPublic, StrokeCreate
from server.services import demos, participants

router = resource_router(tag="demonstrations")


@router.post("/participants/{participant_id}/demonstrations", response_model=DemoPublic,
             status_code=201,
             responses={422: {"description": "the stroke is rejected; detail says why"}})
def submit_demo(participant_id: int, stroke: StrokeCreate, db: SessionDep, who: PrincipalDep,
                settings: SettingsDep, response: Response, session_id: int | None = None):
    """Submit a drawn stroke; it is processed and stored, or rejected with the reason."""
    t0 = time.perf_counter()
    owned(who, participant_id)
    timings: dict[str, float] = {}
    participant = participants.get_participant(db, participant_id)
    # Hand the database connection back before the stroke waits for the processing pool: the
    # token lookup and this read had checked one out, and 24 participants waiting for the pool
    # each held one, so later requests queued for seconds on the engine's 15 connections
    # before their handler began (issue 19 item 14). Nothing is written yet; the rows loaded
    # stay usable (expire_on_commit=False).
    db.commit()
    try:
        row = demos.submit_demo(db, participant=participant,
                                stroke=stroke, session_id=session_id, actor=who.actor,
                                processes=settings.stroke_processes, timings=timings)
    finally:
        # the stroke processing time with its wait for the pool, so that clients (and
        # `navstudy bench api`) can tell it apart from the rest of the request
        if "processing_ms" in timings:
            handler = (time.perf_counter() - t0) * 1e3  # with the lookup and the commit
            response.headers["Server-Timing"] = f"processing;dur={timings['processing_ms']:.2f}"
            # the rest, in Server-Timing's syntax, for `navstudy bench api`'s breakdown
            response.headers["Navstudy-Timing"] = f"handler;dur={handler:.2f}"
    return row


@router.get("/participants/{participant_id}/demonstrations", response_model=list[DemoPublic])
def list_demos(participant_id: int, db: SessionDep, who: PrincipalDep,
               layout: str | None = None, kept: bool | None = None):
    """List a participant's demonstrations, optionally by layout and kept or not."""
    owned(who, participant_id)
    participants.get_participant(db, participant_id)
    return demos.list_demos(db, participant_id=participant_id, layout=layout, kept=kept)


@router.patch("/demonstrations/{demo_id}", response_model=DemoPublic)
def patch_demo(demo_id: int, body: DemoPatch, db: SessionDep, who: PrincipalDep):
    """Keep or discard a demonstration (only kept ones are trained on)."""
    demo = demos.get_demo(db, demo_id, participant_id=who.scope)
    return demos.set_kept(db, demo=demo, kept=body.kept, actor=who.actor)
