"""Quota claims: the slots of a user's daily submission quota to a suite. Why a slot is
taken in one statement, and what the quota allows, is ``benchmark.quota``'s."""

from __future__ import annotations

from datetime import datetime

from sqlalchemy import Select, func, select, update
from sqlalchemy.dialects.postgresql import insert as pg_insert
from sqlalchemy.dialects.sqlite import insert as sqlite_insert
from sqlalchemy.orm import Session

from paloc_server.models import QuotaClaim, Submission


def _count(db: Session, query: Select) -> int:
    return db.scalar(select(func.count()).select_from(query.subquery())) or 0


def quota_claims_since(db: Session, *, suite_id: int, owner_id: int, since: datetime) -> int:
    """How many of the user's slots of the suite were taken after ``since``."""
    return _count(
        db,
        select(QuotaClaim).where(
            QuotaClaim.suite_id == suite_id,
            QuotaClaim.owner_id == owner_id,
            QuotaClaim.claimed_at > since,
        ),
    )


def submissions_since(db: Session, *, suite_id: int, owner_id: int, since: datetime) -> int:
    """How many submissions the user stored to the suite after ``since``."""
    return _count(
        db,
        select(Submission.id).where(
            Submission.suite_id == suite_id,
            Submission.owner_id == owner_id,
            Submission.created_at > since,
        ),
    )


def oldest_quota_claim(
    db: Session, *, suite_id: int, owner_id: int, since: datetime
) -> datetime | None:
    """When the oldest of the user's slots taken after ``since`` was taken."""
    return db.scalar(
        select(QuotaClaim.claimed_at)
        .where(
            QuotaClaim.suite_id == suite_id,
            QuotaClaim.owner_id == owner_id,
            QuotaClaim.claimed_at > since,
        )
        .order_by(QuotaClaim.claimed_at)
        .limit(1)
    )


def take_quota_slot(
    db: Session, *, suite_id: int, owner_id: int, slot: int, now: datetime, expired: datetime
) -> bool:
    """One statement that takes ``slot`` (free, or claimed at ``expired`` or before) or finds
    it taken; True when this call took it."""
    renewed = db.execute(
        update(QuotaClaim)
        .where(
            QuotaClaim.suite_id == suite_id,
            QuotaClaim.owner_id == owner_id,
            QuotaClaim.slot == slot,
            QuotaClaim.claimed_at <= expired,
        )
        .values(claimed_at=now)
        .execution_options(synchronize_session=False)
    )
    if renewed.rowcount == 1:
        return True
    insert = pg_insert if db.get_bind().dialect.name == "postgresql" else sqlite_insert
    added = db.execute(
        insert(QuotaClaim)
        .values(suite_id=suite_id, owner_id=owner_id, slot=slot, claimed_at=now)
        .on_conflict_do_nothing(index_elements=["suite_id", "owner_id", "slot"])
        .returning(QuotaClaim.id)
    )
    return added.scalar_one_or_none() is not None
