"""Hidden ground truth stays hidden: a run designated as the hidden ground truth of a suite
sequence (in any version, so an old version does not leak it either) gives members scores
against it, never its poses, outputs, logs, viewer scene or comparisons. Its owner (the
maintainer who computed it) and admins see everything."""

from __future__ import annotations

from typing import Any

from sqlalchemy.orm import Session

from paloc_server import crud
from paloc_server.models import Evaluation, Run, User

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


class HiddenTruthError(crud.ForbiddenError):
    """A member asked for something that would reveal a hidden ground truth (403)."""


def sees_truth(user: User, run: Run) -> bool:
    return user.role == "admin" or run.owner_id == user.id


def guard_truth(db: Session, user: User, run: Run) -> None:
    """Refuse (403) what would reveal ``run``'s trajectory when it is a hidden ground truth."""
    if sees_truth(user, run):
        return
    suite = crud.hiding_suite(db, run_id=run.id)
    if suite is not None:
        raise HiddenTruthError(
            f"run {run.id} is the hidden ground truth of benchmark {suite!r}: its poses, "
            "outputs and plots are not published; submit to the benchmark to be scored"
        )


def visible_evaluation(db: Session, user: User, ident: int) -> Evaluation:
    """An evaluation ``user`` may see (``crud.get_visible_evaluation``); a reader of a hidden
    ground truth's run is refused (403) someone else's evaluation against it."""
    evaluation = crud.get_visible_evaluation(db, ident=ident, user=user)
    if user.role != "admin" and evaluation.owner_id != user.id:
        guard_truth(db, user, db.get(Run, evaluation.run_id))
    return evaluation


def hidden_from(db: Session, user: User, run: Run) -> str | None:
    """The suite hiding ``run`` from ``user``, or None when the user may see it."""
    return None if sees_truth(user, run) else crud.hiding_suite(db, run_id=run.id)


def visible_result(entry: dict[str, Any], may_see: bool) -> dict[str, Any]:
    """A sequence result as ``user`` may see it: the whole report for a public sequence (or
    for whoever may see the ground truth), only the aggregate figures for a hidden one."""
    if may_see or not entry.get("hidden"):
        return entry
    return {key: entry.get(key) for key in AGGREGATE_KEYS}
