"""Leaderboards of a suite version, overall or for one sequence: one row per method label,
from its best submission, its latest, or the median of its latest N (so a method is ranked
on what it does repeatably, not on one lucky run); sortable, filterable, CSV or JSON."""

from __future__ import annotations

import csv
import io
import statistics
from collections.abc import Iterable
from dataclasses import dataclass
from typing import Any, Literal

from paloc_server.models import Submission, SubmissionScore

Aggregate = Literal["best", "latest", "median"]
SortKey = Literal[
    "score", "ate_rmse", "rpe_rmse", "drift_pct", "drift_deg_per_m", "coverage", "created", "label"
]
# the natural order of each key: more points and coverage first, smaller errors first
DESCENDING = {"score", "coverage", "created"}
NUMBERS = ("score", "ate_rmse", "rpe_rmse", "drift_pct", "drift_deg_per_m", "coverage")
COLUMNS = ("rank", "label", "username", "submissions", "submission_id", *NUMBERS, "created_at")


@dataclass
class Scored:
    """One submission's figures on the board (overall, or one sequence's)."""

    submission: Submission
    username: str
    figures: dict[str, float | None]


def figures_of(score: SubmissionScore, sequence: str | None) -> dict[str, float | None] | None:
    if sequence is None:
        return {name: getattr(score, name) for name in NUMBERS}
    entry = next((s for s in score.sequences if s["sequence"] == sequence), None)
    return None if entry is None else {name: entry.get(name) for name in NUMBERS}


def label_of(submission: Submission) -> str:
    return submission.label or f"submission {submission.id}"


def _better(a: Scored, b: Scored) -> bool:
    """More points, then the smaller ATE, then the earlier submission."""
    key = lambda s: (-(s.figures["score"] or 0), s.figures["ate_rmse"] or 1e300, s.submission.id)  # noqa: E731
    return key(a) < key(b)


def _median(values: list[float | None]) -> float | None:
    present = [v for v in values if v is not None]
    return statistics.median(present) if present else None


def _row(label: str, group: list[Scored], aggregate: Aggregate, n: int) -> dict[str, Any]:
    newest = sorted(group, key=lambda s: s.submission.id, reverse=True)
    if aggregate == "latest":
        pick, figures = newest[0], newest[0].figures
    elif aggregate == "best":
        pick = newest[0]
        for candidate in newest[1:]:
            if _better(candidate, pick):
                pick = candidate
        figures = pick.figures
    else:
        window = newest[:n]
        pick = window[0]
        figures = {name: _median([s.figures[name] for s in window]) for name in NUMBERS}
    return {
        "label": label,
        "username": pick.username,
        "submissions": len(group) if aggregate != "median" else min(n, len(group)),
        "submission_id": pick.submission.id,
        **figures,
        "created_at": pick.submission.created_at,
    }


def board(
    scored: Iterable[Scored],
    aggregate: Aggregate = "best",
    n: int = 3,
    sort: SortKey = "score",
    reverse: bool = False,
    label: str | None = None,
) -> list[dict[str, Any]]:
    """Rows ranked by ``sort`` in its natural order (``reverse`` flips it); ``label`` keeps
    the labels containing it (case-insensitive)."""
    groups: dict[str, list[Scored]] = {}
    for item in scored:
        name = label_of(item.submission)
        if label and label.lower() not in name.lower():
            continue
        groups.setdefault(name, []).append(item)
    rows = [_row(name, group, aggregate, n) for name, group in groups.items()]
    field = "created_at" if sort == "created" else sort
    present = [r for r in rows if r[field] is not None]
    absent = [r for r in rows if r[field] is None]  # always last
    present.sort(key=lambda r: (r["ate_rmse"] is None, r["ate_rmse"] or 0, r["submission_id"]))
    present.sort(key=lambda r: r[field], reverse=(sort in DESCENDING) != reverse)
    ranked = present + absent
    for rank, row in enumerate(ranked, 1):
        row["rank"] = rank
    return ranked


# a cell a spreadsheet would run as a formula (=HYPERLINK(...), +cmd, -2+3, @SUM)
FORMULA_STARTS = ("=", "+", "-", "@", "\t", "\r")


def safe_cell(value: Any) -> Any:
    """A text cell that starts like a formula, prefixed with ``'`` so a spreadsheet shows it
    as text; numbers (a negative one too) are left as they are."""
    if isinstance(value, str) and value.startswith(FORMULA_STARTS):
        return "'" + value
    return value


def to_csv(rows: list[dict[str, Any]]) -> str:
    out = io.StringIO()
    # RFC 4180 line ends: a cell holding a CR or LF is then quoted, not a broken row
    writer = csv.DictWriter(out, fieldnames=COLUMNS, extrasaction="ignore", lineterminator="\r\n")
    writer.writeheader()
    for row in rows:
        cells = {**row, "created_at": row["created_at"].isoformat()}
        writer.writerow({key: safe_cell(value) for key, value in cells.items()})
    return out.getvalue()
