"""Evaluations: an uploaded SLAM trajectory scored against a run's ground truth."""

from __future__ import annotations

from typing import Any

from sqlalchemy import select
from sqlalchemy.orm import Session

from paloc_server.crud.access import get_visible
from paloc_server.crud.errors import NotFoundError
from paloc_server.models import Evaluation, Run, User


def get_visible_evaluation(db: Session, *, ident: int, user: User) -> Evaluation:
    """An evaluation as its owner, an admin or a reader of its run may see it (else not
    found); a hidden ground truth's guard is the caller's (``benchmark.hidden``)."""
    evaluation = db.get(Evaluation, ident)
    if evaluation is None:
        raise NotFoundError("evaluation", ident)
    if user.role != "admin" and evaluation.owner_id != user.id:
        # readers of the run may see it
        get_visible(db, model=Run, ident=evaluation.run_id, user=user)
    return evaluation


def evaluations_of_run(db: Session, *, run_id: int) -> list[Evaluation]:
    stmt = select(Evaluation).where(Evaluation.run_id == run_id)
    return list(db.scalars(stmt.order_by(Evaluation.id)))


def scored_on_sequence(db: Session, *, sequence_id: int) -> list[Any]:
    """(evaluation, its run's verdict) of every scored evaluation on the sequence's runs, best
    ATE first."""
    return list(
        db.execute(
            select(Evaluation, Run.quality_verdict)
            .join(Run, Run.id == Evaluation.run_id)
            .where(Run.sequence_id == sequence_id, Evaluation.ate_rmse.is_not(None))
            .order_by(Evaluation.ate_rmse, Evaluation.id)
        ).all()
    )
