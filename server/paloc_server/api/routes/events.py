"""Server-sent events for runs: ``GET /api/v1/runs/events`` pushes a run's status whenever its
(state, progress, attempt) changes, so the web UI need not poll.

The workers write progress to the database, not to this process, so the stream polls the
database cheaply (one narrow query every ``POLL_SECONDS``) and sends the full status
(as ``GET /runs/{id}``) only for runs whose fingerprint changed. The first poll sends every
visible run, so a (re)connecting client starts from the current state.
"""

from __future__ import annotations

import asyncio
import json
from collections.abc import AsyncIterator
from typing import Annotated

from fastapi import APIRouter, Query, Request
from fastapi.concurrency import run_in_threadpool
from fastapi.responses import StreamingResponse
from sqlalchemy.orm import Session, sessionmaker

from paloc_server import crud
from paloc_server.api.deps import StreamUser
from paloc_server.api.routes.runs import run_detail
from paloc_server.models import User

POLL_SECONDS = 0.5
HEARTBEAT_SECONDS = 15.0  # a comment line, so idle proxies keep the connection open
RETRY_MS = 2000  # EventSource's reconnect delay after the stream drops
MAX_RUNS = 200  # the newest runs watched, as many as the web runs list shows

router = APIRouter(prefix="/runs", tags=["runs"])
Fingerprints = dict[int, str]


def changed_runs(
    make_session: sessionmaker[Session], user_id: int, run_id: int | None, seen: Fingerprints
) -> list[str] | None:
    """Status JSON of the visible runs whose fingerprint differs from ``seen`` (updated in
    place); None once the user no longer exists."""
    with make_session() as db:
        user = db.get(User, user_id)
        if user is None:
            return None
        rows = crud.run_fingerprints(db, user=user, run_id=run_id, limit=MAX_RUNS)
        fresh = {
            ident: json.dumps([state, progress, attempt], sort_keys=True, default=str)
            for ident, state, progress, attempt in rows
        }
        changed = sorted(i for i, fp in fresh.items() if seen.get(i) != fp)
        seen.update({i: fresh[i] for i in changed})
        return [
            run_detail(db, run, user).model_dump_json() for run in crud.runs_by_ids(db, ids=changed)
        ]


async def stream(
    request: Request, user_id: int, run_id: int | None, timeout: float | None
) -> AsyncIterator[str]:
    loop = asyncio.get_running_loop()
    started = last_sent = loop.time()
    seen: Fingerprints = {}
    yield f"retry: {RETRY_MS}\n\n"
    while True:
        payloads = await run_in_threadpool(
            changed_runs, request.app.state.sessionmaker, user_id, run_id, seen
        )
        if payloads is None:
            return
        for payload in payloads:
            yield f"event: run\ndata: {payload}\n\n"
        now = loop.time()
        if payloads:
            last_sent = now
        elif now - last_sent >= HEARTBEAT_SECONDS:
            yield ": heartbeat\n\n"
            last_sent = now
        if (timeout is not None and now - started >= timeout) or await request.is_disconnected():
            return
        await asyncio.sleep(POLL_SECONDS)


@router.get(
    "/events",
    response_class=StreamingResponse,
    summary="Server-sent events: a run's status whenever its state or progress changes",
    responses={
        200: {
            "content": {"text/event-stream": {}},
            "description": "`event: run` with the status JSON of "
            "`GET /runs/{id}`; `: heartbeat` comments",
        }
    },
)
def run_events(
    request: Request,
    user: StreamUser,
    run_id: Annotated[int | None, Query(ge=1, le=2**31 - 1, description="only this run")] = None,
    timeout: Annotated[
        float | None,
        Query(
            gt=0,
            le=86400,
            description="end the stream after this many seconds "
            "(default: when the client disconnects)",
        ),
    ] = None,
) -> StreamingResponse:
    return StreamingResponse(
        stream(request, user.id, run_id, timeout),
        media_type="text/event-stream",
        headers={"Cache-Control": "no-cache", "X-Accel-Buffering": "no"},
    )
