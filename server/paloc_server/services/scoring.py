"""Scoring an uploaded SLAM result against a run's ground truth with ``paloc.eval``.

The reference trajectory is the run's ``trajectory_tum`` output; the reference map for the
optional ACC/COM part is the run's prior map. Reports are the evaluation module's versioned
JSON, so stored scores can be recomputed when the evaluator version changes.

By default only the run's *certified* frames (``status`` in its ``diagnostics.csv``) are
ground truth: a bridged or lost pose is the engine's best guess, and scoring a SLAM system
against it would blame the SLAM system for the engine's error. ``frames="all"`` scores against
every pose; the report's ``ground_truth`` block says which was used and the run's verdict.
"""

from __future__ import annotations

import csv
import json
from pathlib import Path
from typing import Annotated, Any, Literal

import numpy as np
from pydantic import BaseModel, ConfigDict, Field
from sqlalchemy.orm import Session

from paloc.core.trajectory import Trajectory, TrajectoryError
from paloc.errors import InputFileError, PalocError
from paloc.eval.options import Align, DeltaUnit, MapEvalOptions, TrajectoryEvalOptions
from paloc_server import crud
from paloc_server.core.storage import Storage
from paloc_server.models import Run

STAMP_TOLERANCE_S = 1e-4  # a trajectory pose is the diagnostics row of the same frame


# Evaluation choices a client may set; recorded next to the numbers. Every number is finite
# and in a range the evaluator can use (an unknown key is refused). ``format`` is the
# uploaded trajectory's, ``frames`` the run poses scored against (certified or all); the
# others set options of ``paloc.eval`` of the same type (``rpe_delta``: one of ``rpe_deltas``,
# ``map_voxel``: ``MapEvalOptions.voxel``), with the API's defaults and limits (docs/api.md,
# "Evaluations"). No docstring: it would become the JSON schema's description.
class ScoreParams(BaseModel):
    model_config = ConfigDict(extra="forbid", allow_inf_nan=False)

    format: Literal["auto", "tum", "kitti", "euroc"] = "auto"
    align: Align = Align.SE3
    n_align: int | None = Field(None, ge=3, le=10**9, strict=True)
    t_max_diff: float = Field(0.02, ge=0, le=10)
    t_offset: Annotated[float, Field(ge=-3600, le=3600)] | Literal["auto"] = 0.0
    rpe_delta: float = Field(1.0, gt=0, le=10**6)
    rpe_unit: DeltaUnit = DeltaUnit.FRAMES
    map_voxel: float | None = Field(0.1, ge=0.001, le=10)
    map_icp: bool = Field(False, strict=True)
    frames: Literal["certified", "all"] = "certified"

    def trajectory_options(self) -> TrajectoryEvalOptions:
        """The trajectory evaluation these choices ask for."""
        return TrajectoryEvalOptions(
            align=self.align,
            n_align=self.n_align,
            t_max_diff=self.t_max_diff,
            t_offset=self.t_offset,
            rpe_deltas=(self.rpe_delta,),
            rpe_unit=self.rpe_unit,
        )

    def map_options(self) -> MapEvalOptions:
        """The map evaluation these choices ask for; ``map_voxel`` applies when the maps are
        loaded (``score_map``)."""
        return MapEvalOptions(icp=self.map_icp)


def certified_times(diagnostics: Path | None) -> np.ndarray | None:
    """Times of the run's certified frames, or None when its diagnostics carry no status
    (an engine that does not certify frames: every pose is used)."""
    if diagnostics is None or not Path(diagnostics).exists():
        return None
    with open(diagnostics, newline="") as handle:
        rows = list(csv.DictReader(handle))
    if not rows or "status" not in rows[0]:
        return None
    return np.array(
        [float(r["t"]) for r in rows if r["status"] == "certified" and int(r["frame"]) >= 0]
    )


def ground_truth_poses(
    reference: Trajectory, certified: np.ndarray | None, frames: str
) -> tuple[Trajectory, dict[str, Any]]:
    """The reference poses to score against and the report's note on them."""
    note: dict[str, Any] = {"frames": frames, "poses": len(reference), "total": len(reference)}
    if frames == "all" or certified is None:
        if certified is None:
            note["frames"] = "all (the run has no per-frame status)"
        return reference, note
    stamps, keep = reference.timestamps, np.zeros(len(reference), bool)
    if len(certified):
        after = np.searchsorted(certified, stamps)
        below = certified[np.clip(after - 1, 0, len(certified) - 1)]
        above = certified[np.clip(after, 0, len(certified) - 1)]
        keep = np.minimum(np.abs(stamps - below), np.abs(stamps - above)) < STAMP_TOLERANCE_S
    if not keep.any():
        raise TrajectoryError(
            'the run has no certified frame to score against (params.frames "all" scores '
            "against every pose)"
        )
    note["poses"] = int(keep.sum())
    return reference.subset(np.flatnonzero(keep)), note


def score_trajectory(
    reference: Path,
    estimate: Path,
    params: ScoreParams,
    inputs: dict[str, Any],
    certified: np.ndarray | None = None,
) -> dict[str, Any]:
    """The evaluation report, with ``ground_truth``: which reference poses were used."""
    from paloc.eval.report import to_json, trajectory_report
    from paloc.eval.trajectory_eval import evaluate_trajectories
    from paloc.io.trajectory_io import read_trajectory

    ref, note = ground_truth_poses(read_trajectory(reference, "tum"), certified, params.frames)
    est = read_trajectory(estimate, params.format)
    evaluation = evaluate_trajectories(ref, est, params.trajectory_options())
    return {**json.loads(to_json(trajectory_report(evaluation, inputs))), "ground_truth": note}


def trajectory_path(db: Session, storage: Storage, run_id: int) -> Path | None:
    """The run's ground-truth trajectory (TUM), or None before it succeeded."""
    key = crud.artifact_key(db, run_id=run_id, kind="trajectory_tum")
    return storage.path(key) if key else None


def score_against_run(
    db: Session,
    storage: Storage,
    run: Run,
    reference: Path,
    estimate: Path,
    score: ScoreParams,
    inputs: dict[str, Any],
) -> dict[str, Any]:
    """Score against the run's certified poses (or all, as ``score.frames`` says); the
    report's ``ground_truth`` also carries the run's verdict, so a score against a degraded
    ground truth says so wherever it is shown."""
    key = crud.artifact_key(db, run_id=run.id, kind="diagnostics")
    certified = certified_times(storage.path(key) if key else None)
    report = score_trajectory(reference, estimate, score, inputs, certified)
    quality = run.quality or {}
    report["ground_truth"].update(
        run_id=run.id,
        verdict=quality.get("verdict"),
        certified_coverage=quality.get("certified_coverage"),
    )
    return report


def _map_points(path: Path, name: str) -> np.ndarray:
    """A map file's finite points; a file the reader fails on is an ``InputFileError``."""
    from paloc.io.map_loader import load_map

    try:
        return load_map(path).points
    except PalocError:
        raise
    except (ValueError, OSError, RuntimeError, EOFError, IndexError) as error:
        reason = str(error).strip().splitlines()[0] if str(error).strip() else type(error).__name__
        raise InputFileError(path, f"{name} map is not a readable point cloud ({reason})") from None


def score_map(
    reference_map: Path, estimate_map: Path, params: ScoreParams, inputs: dict[str, Any]
) -> dict[str, Any]:
    from paloc.eval.map_metrics import check_extent, evaluate_maps
    from paloc.eval.report import map_report, to_json
    from paloc.io.map_loader import voxel_downsample

    # the extent is checked before voxelising: a point at 1e9 m would overflow the grid
    ref, est = _map_points(reference_map, "reference"), _map_points(estimate_map, "estimated")
    for points, name in ((ref, "reference"), (est, "estimated")):
        check_extent(points, params.map_voxel, name)
    ref, est = voxel_downsample(ref, params.map_voxel), voxel_downsample(est, params.map_voxel)
    evaluation = evaluate_maps(ref, est, params.map_options())
    return json.loads(to_json(map_report(evaluation, inputs)))


def headline(report: dict[str, Any]) -> tuple[float | None, float | None]:
    """(ATE translation RMSE, first RPE translation RMSE) of a trajectory report."""
    traj = report.get("trajectory", {})
    ate = traj.get("ape", {}).get("translation", {}).get("rmse")
    rpe = (traj.get("rpe", {}).get("translation") or [{}])[0].get("rmse")
    return ate, rpe
