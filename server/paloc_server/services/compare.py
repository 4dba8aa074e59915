"""Comparison of runs: each later run's trajectory scored against the first one's."""

from __future__ import annotations

from pathlib import Path
from typing import Any

from paloc.errors import PalocError
from paloc_server.services.scoring import ScoreParams, headline, score_trajectory


def compare_runs(trajectories: list[tuple[int, Path | None]]) -> list[dict[str, Any]]:
    """``trajectories`` = (run id, TUM path or None); the first one is the reference."""
    ref_id, reference = trajectories[0]
    out: list[dict[str, Any]] = []
    for run_id, other in trajectories[1:]:
        entry: dict[str, Any] = {"run_id": run_id, "reference_run_id": ref_id}
        if reference is None or other is None:
            entry["error"] = "both runs need a trajectory (succeeded runs only)"
        else:
            try:
                report = score_trajectory(
                    reference, other, ScoreParams(format="tum", align="none"), {}
                )
                entry["ape_translation_rmse_m"], entry["rpe_translation_rmse_m"] = headline(report)
                entry["report"] = report
            except PalocError as error:
                entry["error"] = str(error)
        out.append(entry)
    return out
