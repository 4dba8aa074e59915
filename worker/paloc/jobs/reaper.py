"""The reaper: re-queues runs whose worker stopped heartbeating (killed, OOM, host lost).

huey drops a task whose consumer is SIGKILLed, so the DB decides: a ``running`` row with a
stale heartbeat goes back to ``queued`` (or ``failed`` once attempts are used up) through a
conditional UPDATE, and only the reaper whose UPDATE matched enqueues it. Runs left queued for
long without being claimed (a queue message lost) are enqueued again; a duplicate message is
harmless because claiming is atomic.
"""

from __future__ import annotations

import logging
import threading
from datetime import timedelta

from sqlalchemy import select, update
from sqlalchemy.orm import Session

from paloc_server.models import Run, RunAttempt, utcnow

log = logging.getLogger("paloc.jobs")
REQUEUE_QUEUED_FACTOR = 10


def reap(db: Session, stale_after_s: float) -> list[int]:
    """Release runs with stale leases; returns the ids to enqueue again."""
    now = utcnow()
    cutoff = now - timedelta(seconds=stale_after_s)
    stale = db.execute(select(Run.id, Run.attempt, Run.max_attempts)
                       .where(Run.state == "running", Run.heartbeat_at < cutoff)).all()
    requeue: list[int] = []
    for run_id, attempt, max_attempts in stale:
        exhausted = attempt >= max_attempts
        values = ({"state": "failed", "finished_at": now,
                   "error": f"worker lost {attempt} times; giving up"} if exhausted else
                  {"state": "queued", "queued_at": now, "worker": None, "worker_pid": None,
                   "error": "worker lost; re-queued"})
        matched = db.execute(
            update(Run)
            .where(Run.id == run_id, Run.attempt == attempt, Run.state == "running",
                   Run.heartbeat_at < cutoff)
            .values(heartbeat_at=None, **values)
        ).rowcount
        if matched:
            db.execute(update(RunAttempt)
                       .where(RunAttempt.run_id == run_id, RunAttempt.attempt == attempt)
                       .values(outcome="lost", finished_at=now, error="heartbeat stopped"))
            log.warning("run %s attempt %s lost its worker: %s", run_id, attempt,
                        values["state"])
            if not exhausted:
                requeue.append(run_id)
    forgotten_cutoff = now - timedelta(seconds=stale_after_s * REQUEUE_QUEUED_FACTOR)
    forgotten = db.scalars(select(Run.id).where(Run.state == "queued",
                                                Run.queued_at < forgotten_cutoff)).all()
    for run_id in forgotten:
        db.execute(update(Run).where(Run.id == run_id, Run.state == "queued")
                   .values(queued_at=now))
        requeue.append(run_id)
    db.commit()
    return requeue


def reap_and_enqueue(db: Session, stale_after_s: float) -> list[int]:
    from paloc.jobs.tasks import enqueue

    ids = reap(db, stale_after_s)
    for run_id in ids:
        enqueue(run_id)
    return ids


def start_reaper(stop: threading.Event) -> threading.Thread:
    """Run the reaper every ``reaper_seconds`` in a daemon thread until ``stop`` is set."""
    from paloc.jobs.context import job_context

    ctx = job_context()

    def loop() -> None:
        while not stop.wait(ctx.settings.reaper_seconds):
            try:
                with ctx.sessions() as db:
                    reap_and_enqueue(db, ctx.settings.stale_after_seconds)
            except Exception:  # a DB hiccup must not kill the reaper thread
                log.exception("reaper pass failed")

    thread = threading.Thread(target=loop, name="paloc-reaper", daemon=True)
    thread.start()
    return thread
