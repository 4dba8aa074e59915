"""A run's quality verdict, from the engine's ``run.json`` to the run's row.

The worker publishes these fields in the same transaction that moves a run to ``succeeded``,
so a succeeded run never shows without its verdict. The scalar columns (verdict, coverage,
longest gap) let the run list filter and sort; the whole block is kept for the views.
Runs that succeeded before the service stored verdicts get them from their stored report
when the API starts (``backfill``).
"""

from __future__ import annotations

import json
import logging
from pathlib import Path
from typing import Any

from pydantic import ValidationError
from sqlalchemy.orm import Session, sessionmaker

from paloc_server import crud
from paloc_server.core.storage import Storage
from paloc_server.schemas import QualityOut

log = logging.getLogger("paloc_server")
ENGINE_STATUSES = ("finished", "partial")


def quality_fields(report: dict[str, Any] | None) -> dict[str, Any]:
    """Run columns from an engine report: ``engine_status`` always (a report that does not
    say ``partial`` is ``finished``: the engine wrote its trajectory), the verdict columns
    only when the report carries a valid ``quality`` block."""
    report = report if isinstance(report, dict) else {}
    status = report.get("status") if report.get("status") in ENGINE_STATUSES else "finished"
    fields: dict[str, Any] = {
        "engine_status": status,
        "quality_verdict": None,
        "certified_coverage": None,
        "longest_gap_s": None,
        "quality": None,
    }
    block = report.get("quality")
    if not isinstance(block, dict):
        return fields
    ended_early = report.get("error") if status == "partial" else None
    try:
        quality = QualityOut.model_validate({**block, "ended_early": ended_early})
    except ValidationError as error:
        log.warning("the engine's quality block is not readable: %s", error)
        return fields
    fields.update(
        quality_verdict=quality.verdict,
        certified_coverage=quality.certified_coverage,
        longest_gap_s=quality.longest_gap_s,
        quality=quality.model_dump(),
    )
    return fields


def read_report(path: Path) -> dict[str, Any] | None:
    """The engine's ``run.json``, or None when it is missing or not JSON."""
    try:
        report = json.loads(Path(path).read_text())
    except (OSError, ValueError):
        return None
    return report if isinstance(report, dict) else None


def backfill(sessions: sessionmaker[Session], storage: Storage) -> int:
    """Fill the verdict of succeeded runs published without one; returns how many."""
    with sessions() as db:
        rows = crud.runs_missing_quality(db)
        for run, key in rows:
            report = read_report(storage.path(key)) if key else None
            for name, value in quality_fields(report).items():
                setattr(run, name, value)
        db.commit()
    if rows:
        log.info("stored the quality verdict of %d earlier runs", len(rows))
    return len(rows)
