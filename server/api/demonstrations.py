"""Demonstrations: drawn strokes, processed into transitions when submitted."""

from __future__ import annotations

import time

from fastapi import Response
from starlette.concurrency import run_in_threadpool

from server.api.routing import resource_router
from server.deps import PrincipalDep, SessionDep, SettingsDep, owned
from server.schemas import DemoPatch, DemoPublic, StrokeCreate
from server.services import demos, participants

router = resource_router(tag="demonstrations")


@router.post("/participants/{participant_id}/demonstrations", response_model=DemoPublic,
             status_code=201,
             responses={422: {"description": "the stroke is rejected; detail says why"}})
async def submit_demo(participant_id: int, stroke: StrokeCreate, db: SessionDep,
                      who: PrincipalDep, settings: SettingsDep, response: Response,
                      session_id: int | None = None):
    """Submit a drawn stroke; it is processed and stored, or rejected with the reason."""
    # async (issue 19 item 14): the stroke waits for the processing pool on the event loop,
    # so 24 waiting strokes hold neither a thread nor a database connection; then one step in a
    # worker thread checks it against the participant's study and session and stores it
    # (demos.check_submission)
    t0 = time.perf_counter()
    owned(who, participant_id)
    try:
        processed = await demos.process_async(stroke, processes=settings.stroke_processes)
    finally:
        # the stroke processing time with its wait for the pool, so that clients (and
        # `navstudy bench api`) can tell it apart from the rest of the request
        processing = (time.perf_counter() - t0) * 1e3
        response.headers["Server-Timing"] = f"processing;dur={processing:.2f}"

    def store():
        participant = participants.get_participant(db, participant_id)
        return demos.store_demo(db, participant=participant, stroke=stroke,
                                processed=processed, session_id=session_id, actor=who.actor)

    row = await run_in_threadpool(store)
    handler = (time.perf_counter() - t0) * 1e3  # with the lookup and the commits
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
