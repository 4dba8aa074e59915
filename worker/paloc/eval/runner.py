"""File-level entry points shared by the CLI and the service: read, evaluate, write outputs.

Each returns the JSON-ready report (with ``outputs`` listing the files written when an
output directory is given) and the in-memory evaluation, so a caller can render its own view.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from paloc.errors import ConfigError
from paloc.eval.map_metrics import MapEvaluation, evaluate_maps, write_error_map
from paloc.eval.options import MapEvalOptions, TrajectoryEvalOptions
from paloc.eval.report import map_report, trajectory_report, write_json
from paloc.eval.trajectory_eval import (
    TrajectoryEvaluation,
    evaluate_trajectories,
    per_pose_table,
)
from paloc.io.trajectory_io import read_trajectory, write_tum

ERROR_MAP_FORMATS = ("ply", "pcd", "none")


def evaluate_trajectory_files(
    ref: str | Path,
    est: str | Path,
    options: TrajectoryEvalOptions | None = None,
    *,
    ref_format: str = "auto",
    est_format: str = "auto",
    ref_topic: str | None = None,
    est_topic: str | None = None,
    ref_times: str | Path | None = None,
    est_times: str | Path | None = None,
    out: str | Path | None = None,
    diagnostics: str | Path | None = None,
    plots: bool = True,
) -> tuple[dict[str, Any], TrajectoryEvaluation]:
    """Trajectory report for two files/bags; writes report.json and friends into ``out``."""
    opts = options or TrajectoryEvalOptions()
    if diagnostics is not None and not plots:
        raise ConfigError("diagnostics", "the degeneracy timeline is a plot: enable plots")
    ref_traj = read_trajectory(ref, ref_format, ref_topic, ref_times)
    est_traj = read_trajectory(est, est_format, est_topic, est_times)
    ev = evaluate_trajectories(ref_traj, est_traj, opts)
    inputs = {
        "reference": {"path": str(ref), "topic": ref_topic, "poses": len(ref_traj)},
        "estimate": {"path": str(est), "topic": est_topic, "poses": len(est_traj)},
    }
    report = trajectory_report(ev, inputs)
    if out is not None:
        out = Path(out)
        files = write_trajectory_outputs(ev, out, diagnostics, plots)
        report["outputs"] = [str(f) for f in files]
        write_json(out / "report.json", report)
    return report, ev


def write_trajectory_outputs(
    ev: TrajectoryEvaluation, out: Path, diagnostics: str | Path | None = None, plots: bool = True
) -> list[Path]:
    """errors.csv (per matched pose), estimate_aligned.tum and the plots."""
    from paloc.eval import plots as figures

    out.mkdir(parents=True, exist_ok=True)
    table = per_pose_table(ev)
    errors = out / "errors.csv"
    np.savetxt(
        errors,
        np.column_stack(list(table.values())),
        delimiter=",",
        fmt="%.9f",
        header=",".join(table),
        comments="",
    )
    aligned = out / "estimate_aligned.tum"
    write_tum(aligned, ev.est_aligned)
    files = [errors, aligned]
    if plots:
        files += figures.plot_trajectories_top(ev, out / "plots" / "trajectory_top")
        files += figures.plot_error_over_time(ev, out / "plots" / "ape_over_time")
        files += figures.plot_rpe_boxes(ev, out / "plots" / "rpe_boxes")
        if diagnostics is not None:
            files += figures.plot_degeneracy(Path(diagnostics), out / "plots" / "degeneracy")
    return files


def evaluate_map_files(
    ref_map: str | Path,
    est_map: str | Path,
    options: MapEvalOptions | None = None,
    *,
    out: str | Path | None = None,
    error_map: str = "ply",
    plots: bool = True,
) -> tuple[dict[str, Any], MapEvaluation]:
    """Map report for two map files; writes report.json, the error map and the histogram."""
    from paloc.io.map_loader import load_map

    if error_map not in ERROR_MAP_FORMATS:
        raise ConfigError("error_map", f"{error_map!r}; choose one of {ERROR_MAP_FORMATS}")
    opts = options or MapEvalOptions()
    ref_pm, est_pm = load_map(ref_map), load_map(est_map)
    mev = evaluate_maps(ref_pm.points, est_pm.points, opts)
    report = map_report(
        mev, {"reference": ref_pm.info.to_dict(), "estimate": est_pm.info.to_dict()}
    )
    if out is not None:
        from paloc.eval.plots import plot_map_histogram

        out = Path(out)
        out.mkdir(parents=True, exist_ok=True)
        files: list[Path] = []
        if error_map != "none":
            path = out / f"error_map.{error_map}"
            write_error_map(str(path), mev.est_aligned, mev.d_est, max(opts.thresholds))
            files.append(path)
        if plots:
            files += plot_map_histogram(mev, out / "plots" / "map_error_histogram")
        report["outputs"] = [str(f) for f in files]
        write_json(out / "report.json", report)
    return report, mev
