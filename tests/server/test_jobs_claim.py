"""Leases and the reaper on a real database (SQLite file, and PostgreSQL): many threads
claiming the same run get one lease; a reaped lease rejects the old holder's writes; the
reaper re-queues stale runs, fails them once attempts are used up, and leaves fresh ones."""

from __future__ import annotations

import threading
from datetime import timedelta

from sqlalchemy import update

from helpers.db import new_run
from paloc_server import crud
from paloc_server.jobs.reaper import reap
from paloc_server.models import Run, RunAttempt, utcnow


def test_only_one_of_many_claimants_wins(sessions) -> None:  # type: ignore[no-untyped-def]
    run_id = new_run(sessions)
    results: list[int | None] = []
    barrier = threading.Barrier(8)

    def contender(i: int) -> None:
        with sessions() as db:
            barrier.wait()
            results.append(crud.claim_run(db, run_id=run_id, worker=f"w{i}"))

    threads = [threading.Thread(target=contender, args=(i,)) for i in range(8)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert sorted(r for r in results if r is not None) == [1]
    with sessions() as db:
        run = db.get(Run, run_id)
        assert run.state == "running" and run.attempt == 1


def test_reaped_lease_rejects_the_old_holder(sessions) -> None:  # type: ignore[no-untyped-def]
    run_id = new_run(sessions)
    with sessions() as db:
        attempt = crud.claim_run(db, run_id=run_id, worker="old")
        assert crud.heartbeat(db, run_id=run_id, attempt=attempt, progress={"stage": "x"}, pid=123)
        db.execute(
            update(Run)
            .where(Run.id == run_id)
            .values(heartbeat_at=utcnow() - timedelta(seconds=60))
        )
        db.commit()
        assert reap(db, stale_after_s=30) == [run_id]
        assert not crud.heartbeat(db, run_id=run_id, attempt=attempt, progress=None, pid=None)
        assert crud.cancel_requested(db, run_id=run_id, attempt=attempt) is None
        assert not crud.finish_run(db, run_id=run_id, attempt=attempt, state="succeeded")
        db.commit()
        second = crud.claim_run(db, run_id=run_id, worker="new")
        assert second == attempt + 1
        outcomes = [a.outcome for a in db.query(RunAttempt).order_by(RunAttempt.attempt)]
        assert outcomes == ["lost", None]


def test_reaper_fails_after_max_attempts_and_spares_fresh_runs(sessions) -> None:  # type: ignore[no-untyped-def]
    stale_id, fresh_id = new_run(sessions, max_attempts=1), new_run(sessions)
    with sessions() as db:
        crud.claim_run(db, run_id=stale_id, worker="w")
        crud.claim_run(db, run_id=fresh_id, worker="w")
        db.execute(
            update(Run)
            .where(Run.id == stale_id)
            .values(heartbeat_at=utcnow() - timedelta(seconds=60))
        )
        db.commit()
        assert reap(db, stale_after_s=30) == []
        assert db.get(Run, stale_id).state == "failed"
        assert "worker lost" in db.get(Run, stale_id).error
        assert db.get(Run, fresh_id).state == "running"


def test_reaper_reenqueues_long_forgotten_queued_runs(sessions) -> None:  # type: ignore[no-untyped-def]
    forgotten, recent = new_run(sessions), new_run(sessions)
    with sessions() as db:
        db.execute(
            update(Run).where(Run.id == forgotten).values(queued_at=utcnow() - timedelta(hours=1))
        )
        db.commit()
        assert reap(db, stale_after_s=30) == [forgotten]
        assert reap(db, stale_after_s=30) == []  # its queued_at was refreshed
        assert db.get(Run, recent).state == "queued"
