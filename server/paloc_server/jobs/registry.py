"""The worker registry: each ``paloc worker`` keeps a row in ``workers`` fresh, so the API
(``/healthz``, ``/readyz``) can tell whether anything will compute the queued runs, without
reaching into the workers' machines."""

from __future__ import annotations

import logging
import threading
from datetime import timedelta

from sqlalchemy.orm import Session, sessionmaker

from paloc_server import crud
from paloc_server.models import utcnow

log = logging.getLogger("paloc.jobs")
MISSED_BEATS = 3  # a worker not seen for this many periods (+ slack) counts as gone
SLACK_S = 2.0
FORGET_AFTER = timedelta(hours=1)  # rows of workers gone this long are deleted


def alive_after_s(period_s: float) -> float:
    return MISSED_BEATS * period_s + SLACK_S


def readiness(db: Session, period_s: float) -> dict[str, float | int | None]:
    """Live workers and their slots, queued runs and the age of the oldest (s)."""
    now = utcnow()
    cutoff = now - timedelta(seconds=alive_after_s(period_s))
    workers, slots = crud.live_workers(db, seen_since=cutoff)
    queued, oldest = crud.queued_runs(db)
    return {
        "workers": int(workers),
        "slots": int(slots),
        "queued": int(queued),
        "oldest_queued_s": None if oldest is None else round((now - oldest).total_seconds(), 1),
    }


def start_registry(
    sessions: sessionmaker[Session],
    name: str,
    pid: int,
    concurrency: int,
    period_s: float,
    stop: threading.Event,
) -> threading.Thread:
    """Beat every ``period_s`` until ``stop``, then remove the row (a clean exit)."""

    def loop() -> None:
        while True:
            try:
                with sessions() as db:
                    crud.beat_worker(db, name=name, pid=pid, concurrency=concurrency)
            except Exception as error:  # the database may be back at the next beat
                log.warning("worker registry beat failed: %s", error)
            if stop.wait(period_s):
                break
        try:
            with sessions() as db:
                crud.forget_worker(db, name=name)
        except Exception as error:
            log.warning("could not remove worker %s from the registry: %s", name, error)

    thread = threading.Thread(target=loop, name="paloc-registry", daemon=True)
    thread.start()
    return thread
