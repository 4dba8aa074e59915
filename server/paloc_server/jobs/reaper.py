"""The reaper: re-queues runs whose worker stopped heartbeating (killed, OOM, host lost).

huey drops a task whose consumer is SIGKILLed, so the DB decides: a ``running`` row with a
stale heartbeat goes back to ``queued`` (or ``failed`` once attempts are used up) through a
conditional UPDATE, and only the reaper whose UPDATE matched enqueues it. Runs left queued for
long without being claimed (a queue message lost) are enqueued again; a duplicate message is
harmless because claiming is atomic.

Every worker and every API process runs one, so a run is re-queued within
``PALOC_STALE_AFTER_SECONDS`` + ``PALOC_REAPER_SECONDS`` even when no worker is left. It
also removes the work directories of attempts that ended without their worker cleaning up
(keeping their logs), and forgets workers long gone from the registry.
"""

from __future__ import annotations

import logging
import re
import threading
import time
from datetime import datetime, timedelta
from typing import Any

from sqlalchemy import Row
from sqlalchemy.orm import Session

from paloc_server import crud
from paloc_server.core.storage import Storage
from paloc_server.jobs.context import JobContext
from paloc_server.jobs.registry import FORGET_AFTER
from paloc_server.jobs.tasks import enqueue
from paloc_server.models import utcnow

log = logging.getLogger("paloc.jobs")
REQUEUE_QUEUED_FACTOR = 10
WORK_DIR = re.compile(r"run-(\d+)/attempt-(\d+)$")


def _release(db: Session, lease: Row[Any], now: datetime, reason: str, **held: Any) -> bool:
    """Take a running attempt away from its worker; True if the run should be enqueued."""
    run_id, attempt, max_attempts = lease
    exhausted = attempt >= max_attempts
    released = crud.release_lease(
        db, run_id=run_id, attempt=attempt, give_up=exhausted, now=now, reason=reason, **held
    )
    if not released:
        return False
    log.warning(
        "run %s attempt %s lost its worker (%s): %s",
        run_id,
        attempt,
        reason,
        "failed" if exhausted else "queued",
    )
    return not exhausted


def reap(db: Session, stale_after_s: float) -> list[int]:
    """Release runs with stale leases; returns the ids to enqueue again."""
    now = utcnow()
    cutoff = now - timedelta(seconds=stale_after_s)
    requeue = [
        lease.id
        for lease in crud.stale_leases(db, heartbeat_before=cutoff)
        if _release(db, lease, now, "heartbeat stopped", heartbeat_before=cutoff)
    ]
    forgotten_cutoff = now - timedelta(seconds=stale_after_s * REQUEUE_QUEUED_FACTOR)
    for run_id in crud.forgotten_queued(db, queued_before=forgotten_cutoff):
        crud.refresh_queued_at(db, run_id=run_id, now=now)
        requeue.append(run_id)
    crud.forget_workers(db, seen_before=utcnow() - FORGET_AFTER)
    db.commit()
    return requeue


def release_worker(db: Session, worker: str) -> list[int]:
    """Release every run held by ``worker``, known to be dead (its supervisor reaped it),
    without waiting for its heartbeat to go stale; returns the ids to enqueue."""
    now = utcnow()
    requeue = [
        lease.id
        for lease in crud.leases_of_worker(db, worker=worker)
        if _release(db, lease, now, "worker died", worker=worker)
    ]
    db.commit()
    return requeue


def sweep_work_dirs(db: Session, storage: Storage, min_age_s: float) -> int:
    """Remove work directories of attempts no worker holds any more, idle for ``min_age_s``;
    an attempt's log is stored first if its worker did not. Returns how many were removed."""
    removed = 0
    now = time.time()
    for work in storage.root.glob("work/run-*/attempt-*"):
        match = WORK_DIR.search(work.as_posix())
        if match is None or now - work.stat().st_mtime < min_age_s:
            continue
        run_id, attempt = int(match[1]), int(match[2])
        if crud.lease_held(db, run_id=run_id, attempt=attempt):
            continue
        log_file = work / "log.txt"
        if log_file.exists():
            key = storage.put_file(log_file, suffix=".txt")[0]
            crud.store_attempt_log(db, run_id=run_id, attempt=attempt, log_key=key)
            db.commit()
        storage.remove_work_dir(work)
        removed += 1
    return removed


def enqueue_all(ids: list[int]) -> None:
    for run_id in ids:
        enqueue(run_id)


def reap_and_enqueue(db: Session, stale_after_s: float) -> list[int]:
    ids = reap(db, stale_after_s)
    enqueue_all(ids)
    return ids


def start_reaper(stop: threading.Event, ctx: JobContext | None = None) -> threading.Thread:
    """Run the reaper every ``reaper_seconds`` in a daemon thread until ``stop`` is set."""
    from paloc_server.jobs.context import job_context

    ctx = ctx or job_context()

    def loop() -> None:
        while not stop.wait(ctx.settings.reaper_seconds):
            try:
                with ctx.sessions() as db:
                    reap_and_enqueue(db, ctx.settings.stale_after_seconds)
                    sweep_work_dirs(db, ctx.storage, ctx.settings.stale_after_seconds)
            except Exception:  # a DB hiccup must not kill the reaper thread
                log.exception("reaper pass failed")

    thread = threading.Thread(target=loop, name="paloc-reaper", daemon=True)
    thread.start()
    return thread
