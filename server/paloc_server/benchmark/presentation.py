"""What the API shows of suites and submissions, with hidden ground truth kept hidden: the
run of a hidden sequence and the reports against it only for those who may see it."""

from __future__ import annotations

from typing import Any

from sqlalchemy.orm import Session

from paloc_server import crud
from paloc_server.benchmark.formula import ScoreFormula
from paloc_server.benchmark.hidden import visible_result
from paloc_server.benchmark.leaderboard import NUMBERS
from paloc_server.benchmark.quota import used_today
from paloc_server.models import Submission, SubmissionScore, Suite, User
from paloc_server.schemas import (
    SubmissionDetail,
    SubmissionOut,
    SuiteDetail,
    SuiteSequenceOut,
    SuiteVersionOut,
)


def sees(user: User, owner_id: int | None) -> bool:
    return user.role == "admin" or owner_id == user.id


def suite_detail(db: Session, user: User, suite: Suite, version: int | None) -> SuiteDetail:
    sequences = crud.sequences_of(db, suite=suite, version=version)
    owners = crud.run_owners(db, run_ids={s.run_id for s in sequences})
    return SuiteDetail(
        **{k: getattr(suite, k) for k in SuiteDetail.model_fields if hasattr(suite, k)},
        formula_text=ScoreFormula(**suite.formula).text(),
        shown_version=version or suite.version,
        versions=[
            SuiteVersionOut.model_validate(v) for v in crud.versions_of(db, suite_id=suite.id)
        ],
        sequences=[
            SuiteSequenceOut(
                name=s.name,
                hidden=s.hidden,
                run_id=s.run_id if not s.hidden or sees(user, owners.get(s.run_id)) else None,
            )
            for s in sequences
        ],
        submissions_today=used_today(db, suite, user),
    )


def submission_out(
    submission: Submission, score: SubmissionScore | None, username: str, version: int
) -> SubmissionOut:
    figures = {name: getattr(score, name) if score else None for name in NUMBERS}
    return SubmissionOut(
        id=submission.id,
        suite_id=submission.suite_id,
        label=submission.label,
        username=username,
        created_at=submission.created_at,
        version=version,
        evaluator_version=score.evaluator_version if score else None,
        **figures,
    )


def visible_sequences(
    db: Session, user: User, score: SubmissionScore | None
) -> list[dict[str, Any]]:
    if score is None:
        return []
    owners = crud.run_owners(db, run_ids={e["run_id"] for e in score.sequences})
    return [visible_result(e, sees(user, owners.get(e["run_id"]))) for e in score.sequences]


def submission_detail(
    db: Session, user: User, suite: Suite, submission: Submission, version: int
) -> SubmissionDetail:
    score = crud.score_of(db, submission_id=submission.id, version=version)
    owner = db.get(User, submission.owner_id)
    base = submission_out(submission, score, owner.username if owner else "", version)
    return SubmissionDetail(
        **base.model_dump(),
        formula_text=ScoreFormula(**suite.formula).text(),
        sequences=visible_sequences(db, user, score),
    )


def compare_sequences(a: SubmissionDetail, b: SubmissionDetail) -> list[dict[str, Any]]:
    """Sequence by sequence: both submissions' figures and b minus a."""
    by_name = {e["sequence"]: e for e in b.sequences}
    rows = []
    for first in a.sequences:
        second = by_name.get(first["sequence"], {})
        rows.append(
            {
                "sequence": first["sequence"],
                "hidden": first.get("hidden", False),
                "a": {n: first.get(n) for n in NUMBERS},
                "b": {n: second.get(n) for n in NUMBERS},
                "difference": {
                    n: second[n] - first[n]
                    if first.get(n) is not None and second.get(n) is not None
                    else None
                    for n in NUMBERS
                },
            }
        )
    return rows
