"""The worker registry's rows (``workers``) and what ``/readyz`` reads of the queue."""

from __future__ import annotations

from datetime import datetime

from sqlalchemy import delete, func, select, update
from sqlalchemy.exc import IntegrityError
from sqlalchemy.orm import Session

from paloc_server.models import Run, Worker, utcnow


def beat_worker(db: Session, *, name: str, pid: int, concurrency: int) -> None:
    """Insert or refresh this worker's row."""
    now = utcnow()
    if db.execute(update(Worker).where(Worker.name == name).values(seen_at=now)).rowcount:
        db.commit()
        return
    db.add(Worker(name=name, pid=pid, concurrency=concurrency, started_at=now, seen_at=now))
    try:
        db.commit()
    except IntegrityError:  # a concurrent first beat of the same name
        db.rollback()


def forget_worker(db: Session, *, name: str) -> None:
    db.execute(delete(Worker).where(Worker.name == name))
    db.commit()


def forget_workers(db: Session, *, seen_before: datetime) -> None:
    """Delete the rows of workers last seen before then (in the caller's transaction)."""
    db.execute(delete(Worker).where(Worker.seen_at < seen_before))


def worker_seen_at(db: Session, *, name: str) -> datetime | None:
    return db.scalar(select(Worker.seen_at).where(Worker.name == name))


def live_workers(db: Session, *, seen_since: datetime) -> tuple[int, int]:
    """How many workers were seen since then, and their slots (concurrency) together."""
    workers, slots = db.execute(
        select(func.count(), func.coalesce(func.sum(Worker.concurrency), 0)).where(
            Worker.seen_at >= seen_since
        )
    ).one()
    return workers, slots


def queued_runs(db: Session) -> tuple[int, datetime | None]:
    """How many runs are queued, and since when the oldest of them."""
    queued, oldest = db.execute(
        select(func.count(), func.min(Run.queued_at)).where(Run.state == "queued")
    ).one()
    return queued, oldest
