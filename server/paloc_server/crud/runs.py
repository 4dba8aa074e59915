"""Runs as the API shows and changes them: creation, listing, attempts, outputs and
cancellation. What workers do to a run (leases) is ``crud.leases``."""

from __future__ import annotations

from typing import Any

from sqlalchemy import case, select, update
from sqlalchemy.orm import Session

from paloc_server.crud.access import visible
from paloc_server.models import Artifact, PriorMap, Run, RunAttempt, Sequence, User, utcnow


def create_run(
    db: Session,
    *,
    owner: User,
    sequence: Sequence,
    prior_map: PriorMap,
    preset: str,
    overrides: dict[str, Any],
    initial_pose: list[Any] | None,
    max_attempts: int,
) -> Run:
    run = Run(
        owner_id=owner.id,
        sequence_id=sequence.id,
        map_id=prior_map.id,
        preset=preset,
        overrides=overrides,
        initial_pose=initial_pose,
        max_attempts=max_attempts,
        state="queued",
        progress={"stage": "queued"},
    )
    db.add(run)
    db.flush()
    return run


# worst first: fail, degraded, pass, then runs without a verdict
_VERDICT_RANK = case({"fail": 0, "degraded": 1, "pass": 2}, value=Run.quality_verdict, else_=3)
RUN_ORDERS = {
    "newest": (Run.id.desc(),),
    "oldest": (Run.id.asc(),),
    "verdict": (_VERDICT_RANK, Run.id.desc()),
    "coverage": (Run.certified_coverage.asc().nulls_last(), Run.id.desc()),
    "gap": (Run.longest_gap_s.desc().nulls_last(), Run.id.desc()),
}


def runs_of(
    db: Session,
    *,
    user: User,
    order: str = "newest",
    limit: int = 100,
    state: str | None = None,
    sequence_id: int | None = None,
    verdict: str | None = None,
) -> list[Run]:
    """The runs ``user`` may see, filtered (``verdict="none"``: runs without one)."""
    stmt = visible(select(Run), model=Run, user=user)
    if state:
        stmt = stmt.where(Run.state == state)
    if sequence_id:
        stmt = stmt.where(Run.sequence_id == sequence_id)
    if verdict:
        stmt = stmt.where(
            Run.quality_verdict.is_(None) if verdict == "none" else Run.quality_verdict == verdict
        )
    return list(db.scalars(stmt.order_by(*RUN_ORDERS[order]).limit(limit)))


def attempts_of(db: Session, *, run_id: int) -> list[RunAttempt]:
    stmt = select(RunAttempt).where(RunAttempt.run_id == run_id)
    return list(db.scalars(stmt.order_by(RunAttempt.attempt)))


def attempt_of(db: Session, *, run_id: int, number: int) -> RunAttempt | None:
    return db.scalar(
        select(RunAttempt).where(RunAttempt.run_id == run_id, RunAttempt.attempt == number)
    )


def artifacts_of(db: Session, *, run_id: int) -> list[Artifact]:
    stmt = select(Artifact).where(Artifact.run_id == run_id)
    return list(db.scalars(stmt.order_by(Artifact.kind)))


def artifact_of(db: Session, *, run_id: int, kind: str) -> Artifact | None:
    return db.scalar(select(Artifact).where(Artifact.run_id == run_id, Artifact.kind == kind))


def cancel_run(db: Session, *, run_id: int) -> None:
    """A queued run is cancelled at once; a running one is asked to stop (its worker kills
    the compute process). Both in one transaction, whatever the run's state turns out to be."""
    db.execute(
        update(Run)
        .where(Run.id == run_id, Run.state == "queued")
        .values(
            state="cancelled",
            cancel_requested=True,
            finished_at=utcnow(),
            progress={"stage": "cancelled"},
        )
    )
    db.execute(
        update(Run).where(Run.id == run_id, Run.state == "running").values(cancel_requested=True)
    )


def run_fingerprints(db: Session, *, user: User, run_id: int | None, limit: int) -> list[Any]:
    """(id, state, progress, attempt) of the newest runs ``user`` may see (or of one)."""
    stmt = visible(select(Run.id, Run.state, Run.progress, Run.attempt), model=Run, user=user)
    if run_id is not None:
        stmt = stmt.where(Run.id == run_id)
    return list(db.execute(stmt.order_by(Run.id.desc()).limit(limit)).all())


def runs_by_ids(db: Session, *, ids: list[int]) -> list[Run]:
    if not ids:
        return []
    return list(db.scalars(select(Run).where(Run.id.in_(ids)).order_by(Run.id)))


def run_owners(db: Session, *, run_ids: set[int]) -> dict[int, int]:
    """Run id -> its owner's id."""
    rows = db.execute(select(Run.id, Run.owner_id).where(Run.id.in_(run_ids))).all()
    return dict(rows)


def artifact_key(db: Session, *, run_id: int, kind: str) -> str | None:
    """Where the run's output ``kind`` is stored, or None while it has none."""
    return db.scalar(
        select(Artifact.storage_key).where(Artifact.run_id == run_id, Artifact.kind == kind)
    )


def runs_missing_quality(db: Session) -> list[Any]:
    """(run, its report's storage key or None) of succeeded runs without an engine status:
    runs published before the verdict was stored."""
    return list(
        db.execute(
            select(Run, Artifact.storage_key)
            .outerjoin(Artifact, (Artifact.run_id == Run.id) & (Artifact.kind == "report"))
            .where(Run.state == "succeeded", Run.engine_status.is_(None))
        ).all()
    )
