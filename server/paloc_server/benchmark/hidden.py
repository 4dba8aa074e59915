"""Hidden ground truth stays hidden: a run designated as the hidden ground truth of a suite
sequence (in any version, so an old version does not leak it either) gives members scores
against it, never its poses, outputs, logs, viewer scene or comparisons. Its owner (the
maintainer who computed it) and admins see everything."""

from __future__ import annotations

from typing import Any

from sqlalchemy import select
from sqlalchemy.orm import Session

from paloc_server.crud import ForbiddenError, get_visible_evaluation
from paloc_server.models import Evaluation, Run, Suite, SuiteSequence, SuiteVersion, User

# what a hidden sequence's result shows to members: aggregate figures, no report
AGGREGATE_KEYS = (
    "sequence",
    "hidden",
    "ate_rmse",
    "rpe_rmse",
    "drift_pct",
    "drift_deg_per_m",
    "coverage",
    "matched",
    "ground_truth_poses",
    "score",
    "filename",
    "error",
)


class HiddenTruthError(ForbiddenError):
    """A member asked for something that would reveal a hidden ground truth (403)."""


def hiding_suite(db: Session, run_id: int) -> str | None:
    """The name of a suite whose hidden ground truth ``run_id`` is (or was), else None."""
    return db.scalar(
        select(Suite.name)
        .join(SuiteVersion, SuiteVersion.suite_id == Suite.id)
        .join(SuiteSequence, SuiteSequence.version_id == SuiteVersion.id)
        .where(SuiteSequence.run_id == run_id, SuiteSequence.hidden)
        .limit(1)
    )


def hidden_run_ids(db: Session, run_ids: list[int]) -> set[int]:
    """Which of ``run_ids`` are (or were) the hidden ground truth of a suite sequence."""
    rows = db.scalars(
        select(SuiteSequence.run_id).where(SuiteSequence.run_id.in_(run_ids), SuiteSequence.hidden)
    )
    return set(rows)


def sees_truth(user: User, run: Run) -> bool:
    return user.role == "admin" or run.owner_id == user.id


def guard_truth(db: Session, user: User, run: Run) -> None:
    """Refuse (403) what would reveal ``run``'s trajectory when it is a hidden ground truth."""
    if sees_truth(user, run):
        return
    suite = hiding_suite(db, run.id)
    if suite is not None:
        raise HiddenTruthError(
            f"run {run.id} is the hidden ground truth of benchmark {suite!r}: its poses, "
            "outputs and plots are not published; submit to the benchmark to be scored"
        )


def visible_evaluation(db: Session, user: User, ident: int) -> Evaluation:
    """An evaluation ``user`` may see (``crud.get_visible_evaluation``); a reader of a hidden
    ground truth's run is refused (403) someone else's evaluation against it."""
    evaluation = get_visible_evaluation(db, ident=ident, user=user)
    if user.role != "admin" and evaluation.owner_id != user.id:
        guard_truth(db, user, db.get(Run, evaluation.run_id))
    return evaluation


def hidden_from(db: Session, user: User, run: Run) -> str | None:
    """The suite hiding ``run`` from ``user``, or None when the user may see it."""
    return None if sees_truth(user, run) else hiding_suite(db, run.id)


def visible_result(entry: dict[str, Any], may_see: bool) -> dict[str, Any]:
    """A sequence result as ``user`` may see it: the whole report for a public sequence (or
    for whoever may see the ground truth), only the aggregate figures for a hidden one."""
    if may_see or not entry.get("hidden"):
        return entry
    return {key: entry.get(key) for key in AGGREGATE_KEYS}
