"""Submissions to a benchmark suite and their scores, one per suite version."""

from __future__ import annotations

from sqlalchemy import select
from sqlalchemy.orm import Session

from paloc_server.crud.errors import NotFoundError
from paloc_server.models import Submission, SubmissionScore, Suite, User


def get_submission(db: Session, *, ident: int) -> Submission:
    submission = db.get(Submission, ident)
    if submission is None:
        raise NotFoundError("submission", ident)
    return submission


def submission_of_suite(db: Session, *, suite: Suite, ident: int) -> Submission:
    submission = get_submission(db, ident=ident)
    if submission.suite_id != suite.id:
        raise NotFoundError(f"benchmark {suite.name!r} submission", ident)
    return submission


def submissions_of(db: Session, *, suite_id: int, owner_id: int | None = None) -> list[Submission]:
    stmt = select(Submission).where(Submission.suite_id == suite_id)
    if owner_id is not None:
        stmt = stmt.where(Submission.owner_id == owner_id)
    return list(db.scalars(stmt.order_by(Submission.id.desc())))


def score_of(db: Session, *, submission_id: int, version: int) -> SubmissionScore | None:
    return db.scalar(
        select(SubmissionScore).where(
            SubmissionScore.submission_id == submission_id, SubmissionScore.version == version
        )
    )


def scores_of(
    db: Session, *, suite_id: int, version: int
) -> list[tuple[Submission, SubmissionScore, str]]:
    """Every submission of the suite scored against ``version``, with its user's name."""
    rows = db.execute(
        select(Submission, SubmissionScore, User.username)
        .join(SubmissionScore, SubmissionScore.submission_id == Submission.id)
        .join(User, User.id == Submission.owner_id)
        .where(Submission.suite_id == suite_id, SubmissionScore.version == version)
        .order_by(Submission.id)
    ).all()
    return [(submission, score, name) for submission, score, name in rows]
