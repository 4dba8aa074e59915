"""Leases on runs, as conditional UPDATEs: a run is computed by at most one worker.

Claiming moves ``queued`` to ``running`` and increments ``attempt``; the new attempt number
is the lease. Every later write by the worker matches on (id, attempt, state='running'),
so a worker whose run was re-queued by the reaper finds zero rows and stops. Releasing a
lease (the reaper's, for a worker that stopped heartbeating) matches the same way.
"""

from __future__ import annotations

from datetime import datetime
from typing import Any

from sqlalchemy import Row, select, update
from sqlalchemy.orm import Session

from paloc_server.models import Run, RunAttempt, utcnow


def claim_run(db: Session, *, run_id: int, worker: str, pid: int | None = None) -> int | None:
    """Lease a queued run; returns the attempt number, or None if it is not claimable."""
    current = db.scalar(select(Run.attempt).where(Run.id == run_id, Run.state == "queued"))
    if current is None:
        return None
    now = utcnow()
    result = db.execute(
        update(Run)
        .where(Run.id == run_id, Run.state == "queued", Run.attempt == current)
        .values(
            state="running",
            attempt=current + 1,
            worker=worker,
            worker_pid=pid,
            heartbeat_at=now,
            started_at=now,
            error=None,
            progress={"stage": "starting"},
        )
    )
    if result.rowcount != 1:
        db.rollback()
        return None
    db.add(RunAttempt(run_id=run_id, attempt=current + 1, worker=worker, started_at=now))
    db.commit()
    return current + 1


def _mine(run_id: int, attempt: int) -> tuple[Any, ...]:
    return (Run.id == run_id, Run.attempt == attempt, Run.state == "running")


def heartbeat(
    db: Session, *, run_id: int, attempt: int, progress: dict[str, Any] | None, pid: int | None
) -> bool:
    """Refresh the lease; False means it was lost (reaped or cancelled elsewhere)."""
    values: dict[str, Any] = {"heartbeat_at": utcnow()}
    if progress is not None:
        values["progress"] = progress
    if pid is not None:
        values["worker_pid"] = pid
    ok = db.execute(update(Run).where(*_mine(run_id, attempt)).values(**values)).rowcount == 1
    db.commit()
    return ok


def cancel_requested(db: Session, *, run_id: int, attempt: int) -> bool | None:
    """True/False for a held lease, None if the lease is gone."""
    row = db.execute(select(Run.cancel_requested).where(*_mine(run_id, attempt))).first()
    db.rollback()
    return None if row is None else bool(row[0])


def lease_held(db: Session, *, run_id: int, attempt: int) -> bool:
    """Whether a worker still holds this attempt of the run."""
    return db.scalar(select(Run.id).where(*_mine(run_id, attempt))) is not None


def end_attempt(
    db: Session,
    *,
    run_id: int,
    attempt: int,
    outcome: str,
    error: str | None = None,
    log_key: str | None = None,
) -> None:
    db.execute(
        update(RunAttempt)
        .where(RunAttempt.run_id == run_id, RunAttempt.attempt == attempt)
        .values(finished_at=utcnow(), outcome=outcome, error=error, log_key=log_key)
    )


def store_attempt_log(db: Session, *, run_id: int, attempt: int, log_key: str) -> None:
    """Record an attempt's log, unless its worker stored one."""
    db.execute(
        update(RunAttempt)
        .where(
            RunAttempt.run_id == run_id,
            RunAttempt.attempt == attempt,
            RunAttempt.log_key.is_(None),
        )
        .values(log_key=log_key)
    )


def finish_run(
    db: Session,
    *,
    run_id: int,
    attempt: int,
    state: str,
    error: str | None = None,
    progress: dict[str, Any] | None = None,
    result: dict[str, Any] | None = None,
) -> bool:
    """Move a held run to a final (or back to queued) state in the caller's transaction;
    ``result``: more run columns set with it (a succeeded run's quality verdict)."""
    values: dict[str, Any] = {
        "state": state,
        "error": error,
        "heartbeat_at": None,
        **(result or {}),
    }
    if state == "queued":
        values.update(queued_at=utcnow(), worker=None, worker_pid=None)
    else:
        values["finished_at"] = utcnow()
    if progress is not None:
        values["progress"] = progress
    return db.execute(update(Run).where(*_mine(run_id, attempt)).values(**values)).rowcount == 1


def stale_leases(db: Session, *, heartbeat_before: datetime) -> list[Row[Any]]:
    """(id, attempt, max_attempts) of the running runs last heartbeating before then."""
    return list(
        db.execute(
            select(Run.id, Run.attempt, Run.max_attempts).where(
                Run.state == "running", Run.heartbeat_at < heartbeat_before
            )
        ).all()
    )


def leases_of_worker(db: Session, *, worker: str) -> list[Row[Any]]:
    """(id, attempt, max_attempts) of the running runs ``worker`` holds."""
    return list(
        db.execute(
            select(Run.id, Run.attempt, Run.max_attempts).where(
                Run.state == "running", Run.worker == worker
            )
        ).all()
    )


def release_lease(
    db: Session,
    *,
    run_id: int,
    attempt: int,
    give_up: bool,
    now: datetime,
    reason: str,
    heartbeat_before: datetime | None = None,
    worker: str | None = None,
) -> bool:
    """Take a running attempt away from its worker: the run goes back to ``queued`` (or to
    ``failed`` with ``give_up``) and the attempt is ``lost``. Matches only while the run is
    still so held (and still stale, or still ``worker``'s); False when it no longer was."""
    values = (
        {"state": "failed", "finished_at": now, "error": f"worker lost {attempt} times; giving up"}
        if give_up
        else {
            "state": "queued",
            "queued_at": now,
            "worker": None,
            "worker_pid": None,
            "error": "worker lost; re-queued",
        }
    )
    conditions = [*_mine(run_id, attempt)]
    if heartbeat_before is not None:
        conditions.append(Run.heartbeat_at < heartbeat_before)
    if worker is not None:
        conditions.append(Run.worker == worker)
    matched = db.execute(
        update(Run).where(*conditions).values(heartbeat_at=None, **values)
    ).rowcount
    if not matched:
        return False
    db.execute(
        update(RunAttempt)
        .where(RunAttempt.run_id == run_id, RunAttempt.attempt == attempt)
        .values(outcome="lost", finished_at=now, error=reason)
    )
    return True


def forgotten_queued(db: Session, *, queued_before: datetime) -> list[int]:
    """Runs queued before then and never claimed (their queue message was lost)."""
    return list(
        db.scalars(select(Run.id).where(Run.state == "queued", Run.queued_at < queued_before))
    )


def refresh_queued_at(db: Session, *, run_id: int, now: datetime) -> None:
    """Restart the wait of a still queued run (it is enqueued again)."""
    db.execute(update(Run).where(Run.id == run_id, Run.state == "queued").values(queued_at=now))
