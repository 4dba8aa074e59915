"""Submission quotas: at most ``quota_per_day`` submissions per user and suite in any 24
hours, so nobody tunes a method against the hidden ground truth by trial and error. Admins
are not limited.

A submission takes a quota slot (``QuotaClaim``) before anything of it is read, in its own
transaction committed at once: a submission refused later (a bad file, a missing sequence)
has used its slot too, or a refusal naming what is wrong would be free trial and error.
Taking a slot is one statement that at most one request can win, on SQLite and PostgreSQL
alike: an insert of a slot number below the quota (unique per user and suite), or an update
of a slot whose claim is older than the window. Concurrent submissions therefore never get
more than the quota, without a lock held while they are scored.
"""

from __future__ import annotations

from datetime import datetime, timedelta

from sqlalchemy import func, select, update
from sqlalchemy.dialects.postgresql import insert as pg_insert
from sqlalchemy.dialects.sqlite import insert as sqlite_insert
from sqlalchemy.orm import Session

from paloc_server.models import QuotaClaim, Submission, Suite, User, utcnow

WINDOW = timedelta(days=1)


class QuotaError(Exception):
    """Refused by the quota (429); ``retry_after`` is in seconds."""

    def __init__(self, message: str, retry_after: int):
        self.retry_after = retry_after
        super().__init__(message)


def limited(suite: Suite, user: User) -> bool:
    return suite.quota_per_day is not None and user.role != "admin"


def _active(suite_id: int, user_id: int, now: datetime):  # type: ignore[no-untyped-def]
    return select(QuotaClaim).where(
        QuotaClaim.suite_id == suite_id,
        QuotaClaim.owner_id == user_id,
        QuotaClaim.claimed_at > now - WINDOW,
    )


def used_today(db: Session, suite: Suite, user: User, now: datetime | None = None) -> int:
    """What the quota counts: the slots taken in the last 24 h (refused submissions too); for
    someone the quota does not limit, the submissions stored in that time."""
    now = now or utcnow()
    if limited(suite, user):
        query = _active(suite.id, user.id, now)
    else:
        query = select(Submission.id).where(
            Submission.suite_id == suite.id,
            Submission.owner_id == user.id,
            Submission.created_at > now - WINDOW,
        )
    return db.scalar(select(func.count()).select_from(query.subquery())) or 0


def _refuse(db: Session, suite: Suite, user: User, now: datetime) -> QuotaError:
    oldest = db.scalar(
        select(QuotaClaim.claimed_at)
        .where(
            QuotaClaim.suite_id == suite.id,
            QuotaClaim.owner_id == user.id,
            QuotaClaim.claimed_at > now - WINDOW,
        )
        .order_by(QuotaClaim.claimed_at)
        .limit(1)
    )
    wait = max(1, int(((oldest or now) + WINDOW - now).total_seconds()) + 1)
    return QuotaError(
        f"quota: {suite.quota_per_day} submissions per day to benchmark {suite.name!r} are "
        f"used up (refused ones count too); the next one is possible in {wait // 3600} h "
        f"{wait % 3600 // 60} min",
        wait,
    )


def _take_slot(db: Session, suite_id: int, user_id: int, slot: int, now: datetime) -> bool:
    """One statement that takes ``slot`` or finds it taken; True when this call took it."""
    expired = db.execute(
        update(QuotaClaim)
        .where(
            QuotaClaim.suite_id == suite_id,
            QuotaClaim.owner_id == user_id,
            QuotaClaim.slot == slot,
            QuotaClaim.claimed_at <= now - WINDOW,
        )
        .values(claimed_at=now)
        .execution_options(synchronize_session=False)
    )
    if expired.rowcount == 1:
        return True
    insert = pg_insert if db.get_bind().dialect.name == "postgresql" else sqlite_insert
    added = db.execute(
        insert(QuotaClaim)
        .values(suite_id=suite_id, owner_id=user_id, slot=slot, claimed_at=now)
        .on_conflict_do_nothing(index_elements=["suite_id", "owner_id", "slot"])
        .returning(QuotaClaim.id)
    )
    return added.scalar_one_or_none() is not None


def claim_quota(db: Session, suite: Suite, user: User, now: datetime | None = None) -> None:
    """Take one of ``user``'s slots of ``suite``'s quota, or raise ``QuotaError``. Committed
    in a session of its own, whatever becomes of the submission."""
    if not limited(suite, user):
        return
    now = now or utcnow()
    quota = int(suite.quota_per_day or 0)
    with Session(db.get_bind()) as own:
        # claims beyond today's quota (it was lowered, or slots from before the upgrade)
        # count too; the slots below make the decision atomic
        if used_today(own, suite, user, now) < quota:
            for slot in range(quota):
                if _take_slot(own, suite.id, user.id, slot, now):
                    own.commit()
                    return
                own.commit()  # nothing written: end the transaction before the next slot
        own.rollback()
        raise _refuse(own, suite, user, now)
