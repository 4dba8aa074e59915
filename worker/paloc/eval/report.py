"""Versioned JSON reports of trajectory and map evaluations.

``schema_version`` changes when the layout of the JSON changes; ``evaluator_version`` changes
when a number could change (a definition, a default), so stored results can be re-evaluated
when it differs (the Hilti challenge lesson). Both are inside every report.
"""

from __future__ import annotations

import json
import math
from datetime import UTC, datetime
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from paloc import __version__

if TYPE_CHECKING:
    from paloc.eval.map_metrics import MapEvaluation
    from paloc.eval.trajectory_eval import TrajectoryEvaluation

SCHEMA_VERSION = "1.0"
EVALUATOR_REVISION = 1  # bump when any metric definition or default changes
EVALUATOR_VERSION = f"{__version__}+eval{EVALUATOR_REVISION}"


def _header(kind: str, inputs: dict[str, Any]) -> dict[str, Any]:
    return {
        "schema_version": SCHEMA_VERSION,
        "evaluator_version": EVALUATOR_VERSION,
        "kind": kind,
        "created_utc": datetime.now(UTC).isoformat(timespec="seconds"),
        "inputs": inputs,
    }


def trajectory_report(evaluation: TrajectoryEvaluation, inputs: dict[str, Any]) -> dict[str, Any]:
    """Report of a :class:`~paloc.eval.trajectory_eval.TrajectoryEvaluation`."""
    return {**_header("trajectory", inputs), "trajectory": evaluation.to_dict()}


def map_report(evaluation: MapEvaluation, inputs: dict[str, Any]) -> dict[str, Any]:
    """Report of a :class:`~paloc.eval.map_metrics.MapEvaluation`."""
    return {**_header("map", inputs), "map": evaluation.to_dict()}


def _clean(obj: object) -> object:
    """JSON-safe: numpy scalars/arrays to Python, NaN/inf to None (strict JSON has neither)."""
    if isinstance(obj, dict):
        return {str(k): _clean(v) for k, v in obj.items()}
    if isinstance(obj, list | tuple):
        return [_clean(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return _clean(obj.tolist())
    if isinstance(obj, np.generic):
        return _clean(obj.item())
    if isinstance(obj, float) and not math.isfinite(obj):
        return None
    return obj


def to_json(report: dict[str, Any]) -> str:
    return json.dumps(_clean(report), indent=2, allow_nan=False)


def write_json(path: str | Path, report: dict[str, Any]) -> Path:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(to_json(report) + "\n")
    return path
