"""Submission quotas: at most ``quota_per_day`` submissions per user and suite in any 24
hours, so nobody tunes a method against the hidden ground truth by trial and error. Admins
are not limited."""

from __future__ import annotations

from datetime import datetime, timedelta

from sqlalchemy import func, select
from sqlalchemy.orm import Session

from paloc_server.models import Submission, Suite, User, utcnow

WINDOW = timedelta(days=1)


class QuotaError(Exception):
    """Refused by the quota (429); ``retry_after`` is in seconds."""

    def __init__(self, message: str, retry_after: int):
        self.retry_after = retry_after
        super().__init__(message)


def check_quota(db: Session, suite: Suite, user: User, now: datetime | None = None) -> None:
    if suite.quota_per_day is None or user.role == "admin":
        return
    now = now or utcnow()
    recent = select(Submission.created_at).where(
        Submission.suite_id == suite.id,
        Submission.owner_id == user.id,
        Submission.created_at > now - WINDOW,
    )
    count = db.scalar(select(func.count()).select_from(recent.subquery())) or 0
    if count < suite.quota_per_day:
        return
    oldest = db.scalar(recent.order_by(Submission.created_at).limit(1)) or now
    wait = max(1, int((oldest + WINDOW - now).total_seconds()) + 1)
    raise QuotaError(
        f"quota: {suite.quota_per_day} submissions per day to benchmark {suite.name!r} are "
        f"used up; the next one is possible in {wait // 3600} h {wait % 3600 // 60} min",
        wait,
    )
