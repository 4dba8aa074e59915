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

from sqlalchemy.orm import Session

from paloc_server import crud
from paloc_server.models import Suite, User, utcnow

WINDOW = timedelta(days=1)


class QuotaError(Exception):
    """Refused by the quota (429); ``retry_after`` is in seconds."""

    def __init__(self, message: str, retry_after: int):
        self.retry_after = retry_after
        super().__init__(message)


def limited(suite: Suite, user: User) -> bool:
    return suite.quota_per_day is not None and user.role != "admin"


def used_today(db: Session, suite: Suite, user: User, now: datetime | None = None) -> int:
    """What the quota counts: the slots taken in the last 24 h (refused submissions too); for
    someone the quota does not limit, the submissions stored in that time."""
    now = now or utcnow()
    count = crud.quota_claims_since if limited(suite, user) else crud.submissions_since
    return count(db, suite_id=suite.id, owner_id=user.id, since=now - WINDOW)


def _refuse(db: Session, suite: Suite, user: User, now: datetime) -> QuotaError:
    oldest = crud.oldest_quota_claim(db, suite_id=suite.id, owner_id=user.id, since=now - WINDOW)
    wait = max(1, int(((oldest or now) + WINDOW - now).total_seconds()) + 1)
    return QuotaError(
        f"quota: {suite.quota_per_day} submissions per day to benchmark {suite.name!r} are "
        f"used up (refused ones count too); the next one is possible in {wait // 3600} h "
        f"{wait % 3600 // 60} min",
        wait,
    )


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
                taken = crud.take_quota_slot(
                    own,
                    suite_id=suite.id,
                    owner_id=user.id,
                    slot=slot,
                    now=now,
                    expired=now - WINDOW,
                )
                if taken:
                    own.commit()
                    return
                own.commit()  # nothing written: end the transaction before the next slot
        own.rollback()
        raise _refuse(own, suite, user, now)
