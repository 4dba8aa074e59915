"""Scoring a submission against one suite version with the service's evaluator
(``paloc_server.services.scoring``, i.e. ``paloc.eval``): per sequence ATE, RPE, KITTI drift,
coverage and points, and the overall figures the leaderboard sorts on."""

from __future__ import annotations

import statistics
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from sqlalchemy.orm import Session

from paloc.core.trajectory import TrajectoryError
from paloc.errors import InputFileError, PalocError
from paloc_server.benchmark.files import SubmissionError
from paloc_server.benchmark.formula import ScoreFormula
from paloc_server.core.storage import Storage
from paloc_server.models import Run, Suite, SuiteSequence
from paloc_server.redact import user_message
from paloc_server.services.scoring import ScoreParams, headline, score_against_run, trajectory_path

UNSCORED = {"ate_rmse": None, "rpe_rmse": None, "drift_pct": None, "drift_deg_per_m": None,
            "coverage": 0.0, "matched": 0, "ground_truth_poses": 0, "score": 0.0}  # fmt: skip
HIDDEN_REASON = "cannot be scored against the sequence's hidden ground truth"
HIDDEN_REASONS = {
    "AssociationError": "too few of its poses match the hidden ground truth's times (check "
    "the file's time stamps: the same clock as the sequence's bag)",
    "AlignmentError": "its poses matched to the hidden ground truth cannot be aligned to it",
}
METRICS = ("score", "ate_rmse", "rpe_rmse", "drift_pct", "drift_deg_per_m", "coverage")


@dataclass
class SubmissionResult:
    """What a ``SubmissionScore`` row stores."""

    evaluator_version: str
    sequences: list[dict[str, Any]]
    overall: dict[str, float | None] = field(default_factory=dict)


def _mean(values: list[float | None]) -> float | None:
    present = [v for v in values if v is not None]
    return statistics.fmean(present) if present else None


def sequence_figures(report: dict[str, Any], formula: ScoreFormula) -> dict[str, Any]:
    """The aggregate figures of one sequence's report (all that a hidden sequence shows)."""
    trajectory = report.get("trajectory", {})
    ate, rpe = headline(report)
    drift = trajectory.get("kitti_drift", {})
    matched = trajectory.get("association", {}).get("matched", 0)
    poses = report.get("ground_truth", {}).get("poses") or 0
    coverage = min(1.0, matched / poses) if poses else 0.0
    return {
        "ate_rmse": ate,
        "rpe_rmse": rpe,
        "drift_pct": drift.get("translation_pct") if drift.get("available") else None,
        "drift_deg_per_m": drift.get("rotation_deg_per_m") if drift.get("available") else None,
        "coverage": coverage,
        "matched": matched,
        "ground_truth_poses": poses,
        "score": formula.sequence_score(ate, coverage),
    }


def _about_the_file_only(error: PalocError) -> bool:
    """A malformed submitted file (its own lines, shape, times), not how it fits the truth."""
    text = str(error).lower()
    return isinstance(error, (InputFileError, TrajectoryError)) and not any(
        word in text for word in ("reference", "ground truth", "ground-truth", "spans")
    )


def _score_one(
    db: Session,
    storage: Storage,
    sequence: SuiteSequence,
    filename: str,
    estimate: Path,
    params: ScoreParams,
) -> dict[str, Any]:
    run = db.get(Run, sequence.run_id)
    reference = trajectory_path(db, storage, sequence.run_id)
    if run is None or reference is None:
        raise SubmissionError(f"sequence {sequence.name}: its ground-truth run has no trajectory")
    inputs = {"sequence": sequence.name, "estimate": filename, "run_id": run.id}
    try:
        return score_against_run(db, storage, run, reference, estimate, params, inputs)
    except PalocError as error:
        if sequence.hidden and not _about_the_file_only(error):
            # the evaluator's reasons describe both sides (the reference's time span, its
            # pose count): of a hidden ground truth nothing but that it did not fit is said
            reason = HIDDEN_REASONS.get(type(error).__name__, HIDDEN_REASON)
            raise SubmissionError(f"{filename}: {reason}") from None
        names = {estimate: filename, reference: f"the ground truth of {sequence.name}"}
        message = user_message(str(error), names, [storage.root.resolve(), storage.root])
        raise SubmissionError(
            message if filename in message else f"{filename}: {message}"
        ) from None


def score_submission(
    db: Session,
    storage: Storage,
    suite: Suite,
    sequences: list[SuiteSequence],
    files: dict[str, tuple[str, Path]],
    strict: bool = True,
) -> SubmissionResult:
    """Score every sequence; problems with any file are one ``SubmissionError``. Not
    ``strict`` (re-scoring stored submissions), a sequence that cannot be scored gets 0
    points and its ``error``."""
    params, formula = ScoreParams.model_validate(suite.params), ScoreFormula(**suite.formula)
    rows, problems, versions = [], [], set()
    for sequence in sequences:
        filename, path = files[sequence.name]
        try:
            report = _score_one(db, storage, sequence, filename, path, params)
            figures = sequence_figures(report, formula)
            if figures["matched"] == 0:
                raise SubmissionError(f"{filename}: no pose matches the ground truth's times")
        except SubmissionError as error:
            problems.append(str(error))
            if strict:
                continue
            figures, report = {**UNSCORED, "error": str(error)}, None
        if report is not None:
            versions.add(report.get("evaluator_version", ""))
        rows.append(
            {"sequence": sequence.name, "hidden": sequence.hidden, "run_id": sequence.run_id,
             "filename": filename, **figures, "report": report}
        )  # fmt: skip
    if problems and strict:
        raise SubmissionError("; ".join(problems))
    matched = sum(r["matched"] for r in rows)
    poses = sum(r["ground_truth_poses"] for r in rows)
    overall = {name: _mean([r[name] for r in rows]) for name in METRICS}
    overall["score"] = formula.overall([r["score"] for r in rows])
    overall["coverage"] = matched / poses if poses else 0.0
    return SubmissionResult(",".join(sorted(versions)) or "none", rows, overall)
