"""Benchmark suites and their versions (which run is the ground truth of which sequence).

Suites are readable by every signed-in user (a benchmark is there to be compared against);
what hides a ground truth is ``benchmark.hidden``.
"""

from __future__ import annotations

from sqlalchemy import select
from sqlalchemy.orm import Session

from paloc_server.crud.errors import ForbiddenError, NotFoundError
from paloc_server.models import Suite, SuiteSequence, SuiteVersion, User


def get_suite(db: Session, *, ident: int) -> Suite:
    suite = db.get(Suite, ident)
    if suite is None:
        raise NotFoundError("benchmark", ident)
    return suite


def suite_by_name(db: Session, *, name: str) -> Suite | None:
    return db.scalar(select(Suite).where(Suite.name == name))


def all_suites(db: Session) -> list[Suite]:
    return list(db.scalars(select(Suite).order_by(Suite.id.desc())))


def check_maintainer(*, suite: Suite, user: User) -> None:
    """Changing a suite is for its owner and admins (403 for anyone else)."""
    if user.role != "admin" and suite.owner_id != user.id:
        raise ForbiddenError(f"benchmark {suite.name!r} is maintained by another user")


def versions_of(db: Session, *, suite_id: int) -> list[SuiteVersion]:
    return list(
        db.scalars(
            select(SuiteVersion)
            .where(SuiteVersion.suite_id == suite_id)
            .order_by(SuiteVersion.version)
        )
    )


def sequences_of(db: Session, *, suite: Suite, version: int | None = None) -> list[SuiteSequence]:
    """The sequences of ``version`` (the current one by default), in the suite's order."""
    number = version or suite.version
    rows = list(
        db.scalars(
            select(SuiteSequence)
            .join(SuiteVersion, SuiteVersion.id == SuiteSequence.version_id)
            .where(SuiteVersion.suite_id == suite.id, SuiteVersion.version == number)
            .order_by(SuiteSequence.position)
        )
    )
    if not rows:
        raise NotFoundError(f"benchmark {suite.name!r} version", number)
    return rows


def add_version(
    db: Session, *, suite: Suite, sequences: list[tuple[str, int, bool]], note: str
) -> SuiteVersion:
    """A new version with (name, run id, hidden) per sequence, made the suite's current."""
    number = max((v.version for v in versions_of(db, suite_id=suite.id)), default=0) + 1
    version = SuiteVersion(suite_id=suite.id, version=number, note=note)
    db.add(version)
    db.flush()
    db.add_all(
        SuiteSequence(version_id=version.id, name=name, run_id=run_id, hidden=hidden, position=i)
        for i, (name, run_id, hidden) in enumerate(sequences)
    )
    suite.version = number
    db.flush()
    return version


def hiding_suite(db: Session, *, run_id: int) -> str | None:
    """The name of a suite whose hidden ground truth ``run_id`` is (or was), else None."""
    return db.scalar(
        select(Suite.name)
        .join(SuiteVersion, SuiteVersion.suite_id == Suite.id)
        .join(SuiteSequence, SuiteSequence.version_id == SuiteVersion.id)
        .where(SuiteSequence.run_id == run_id, SuiteSequence.hidden)
        .limit(1)
    )


def hidden_run_ids(db: Session, *, run_ids: list[int]) -> set[int]:
    """Which of ``run_ids`` are (or were) the hidden ground truth of a suite sequence."""
    rows = db.scalars(
        select(SuiteSequence.run_id).where(SuiteSequence.run_id.in_(run_ids), SuiteSequence.hidden)
    )
    return set(rows)
