"""``paloc eval`` (trajectory ATE/RPE) and ``paloc eval-map`` (map ACC/COM) commands.

Thin wrappers: parse options, call ``paloc.eval``, write the JSON report, plots and per-pose
errors into ``--out``, and print a summary (or, with ``--json``, the report to stdout).
"""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from paloc.errors import ConfigError, InputFileError


def _floats(text: str, field: str) -> tuple[float, ...]:
    try:
        values = tuple(float(v) for v in text.replace(" ", "").split(",") if v)
    except ValueError:
        raise ConfigError(field, f"expected comma-separated numbers, got {text!r}") from None
    if not values:
        raise ConfigError(field, "no values given")
    return values


def _offset(text: str) -> float | str:
    if text.strip().lower() == "auto":
        return "auto"
    try:
        return float(text)
    except ValueError:
        raise ConfigError("t_offset", f"give seconds or 'auto', got {text!r}") from None


# -- the arguments and options of ``paloc eval``, each spelled once as an Annotated type ---
RefTrajectory = Annotated[
    Path, typer.Argument(help="Reference trajectory: TUM/KITTI/EuRoC file or a bag.")
]
EstTrajectory = Annotated[
    Path, typer.Argument(help="Estimated trajectory: TUM/KITTI/EuRoC file or a bag.")
]
Align = Annotated[str, typer.Option(help="none | se3 | sim3 | origin (Umeyama for se3/sim3).")]
NAlign = Annotated[int, typer.Option(help="Use only the first N matched poses to align (-1: all).")]
TMaxDiff = Annotated[float, typer.Option(help="Max time difference for a pose pair (s).")]
TOffset = Annotated[str, typer.Option(help="Seconds added to EST stamps, or 'auto' to estimate.")]
Sync = Annotated[str, typer.Option(help="nearest | interpolate (resample the denser trajectory).")]
OffsetSearch = Annotated[float, typer.Option(help="Search range ±S (s) for --t-offset auto.")]
RpeDelta = Annotated[str, typer.Option(help="RPE delta(s), comma-separated, e.g. '1,10,100'.")]
RpeUnit = Annotated[str, typer.Option(help="RPE delta unit: f (frames) or m (metres).")]
AllPairs = Annotated[bool, typer.Option(help="RPE over all pairs, not consecutive ones.")]
PairsFromReference = Annotated[
    bool,
    typer.Option(help="Choose RPE pairs on the reference path (default: the estimate, like evo)."),
]
TrajectoryFormat = Annotated[str, typer.Option(help="auto | tum | kitti | euroc | bag")]
RefTopic = Annotated[
    str | None, typer.Option(help="Pose topic if REF is a bag; TF: /tf:PARENT:CHILD.")
]
EstTopic = Annotated[
    str | None, typer.Option(help="Pose topic if EST is a bag; TF: /tf:PARENT:CHILD.")
]
RefTimes = Annotated[Path | None, typer.Option(help="Times file for a KITTI REF.")]
EstTimes = Annotated[Path | None, typer.Option(help="Times file for a KITTI EST.")]
Diagnostics = Annotated[
    Path | None, typer.Option(help="Engine diagnostics CSV for a degeneracy plot.")
]
TrajectoryOut = Annotated[
    Path | None, typer.Option(help="Directory for report.json, errors.csv and plots.")
]
# ``paloc eval-map`` takes it too
JsonOut = Annotated[bool, typer.Option("--json", help="Print the JSON report to stdout.")]
TrajectoryPlots = Annotated[bool, typer.Option(help="Write plots (PNG and SVG) into --out.")]


def evaluate(
    ref: RefTrajectory,
    est: EstTrajectory,
    align: Align = "none",
    n_align: NAlign = -1,
    t_max_diff: TMaxDiff = 0.01,
    t_offset: TOffset = "0",
    sync: Sync = "nearest",
    offset_search: OffsetSearch = 1.0,
    rpe_delta: RpeDelta = "1",
    rpe_unit: RpeUnit = "f",
    all_pairs: AllPairs = False,
    pairs_from_reference: PairsFromReference = False,
    ref_format: TrajectoryFormat = "auto",
    est_format: TrajectoryFormat = "auto",
    ref_topic: RefTopic = None,
    est_topic: EstTopic = None,
    ref_times: RefTimes = None,
    est_times: EstTimes = None,
    diagnostics: Diagnostics = None,
    out: TrajectoryOut = None,
    json_out: JsonOut = False,
    plots: TrajectoryPlots = True,
) -> None:
    """Score an estimated trajectory against a reference: APE/ATE, RPE, KITTI drift."""
    from paloc.eval.options import TrajectoryEvalOptions
    from paloc.eval.report import to_json
    from paloc.eval.runner import evaluate_trajectory_files

    opts = TrajectoryEvalOptions(
        align=align,
        n_align=None if n_align == -1 else n_align,
        t_max_diff=t_max_diff,
        t_offset=_offset(t_offset),
        sync=sync,
        offset_search_s=offset_search,
        rpe_deltas=_floats(rpe_delta, "rpe_delta"),
        rpe_unit=rpe_unit,
        rpe_all_pairs=all_pairs,
        rpe_pairs_from_reference=pairs_from_reference,
    )
    report, ev = evaluate_trajectory_files(
        ref,
        est,
        opts,
        ref_format=ref_format,
        est_format=est_format,
        ref_topic=ref_topic,
        est_topic=est_topic,
        ref_times=ref_times,
        est_times=est_times,
        out=out,
        diagnostics=diagnostics,
        plots=plots,
    )
    if json_out:
        typer.echo(to_json(report))
    else:
        _print_trajectory_summary(ev, out)


def _print_trajectory_summary(ev, out: Path | None) -> None:
    a, al = ev.association, ev.alignment
    lines = [
        f"matched {a.n_matched} of {min(a.n_ref, a.n_est)} poses (reference {a.n_ref}, "
        f"estimate {a.n_est}; max_diff {a.max_diff:g} s, offset {a.offset:.6g} s"
        + (" estimated)" if ev.offset_estimate else ")")
        + (
            f"; repeated stamps kept, as evo does: reference {a.repeated_ref}, estimate "
            f"{a.repeated_est}"
            if a.repeated_ref or a.repeated_est
            else ""
        ),
        f"alignment: {al.method}"
        + (f" on {al.n_used} poses, scale {al.scale:.6g}" if al.method in ("se3", "sim3") else ""),
    ]
    for key, label in (
        ("translation", "APE translation (m)"),
        ("rotation_angle_deg", "APE rotation [deg]"),
    ):
        s = ev.ape[key].stats
        lines.append(
            f"{label:24s} rmse {s['rmse']:.6g}  mean {s['mean']:.6g}  "
            f"median {s['median']:.6g}  max {s['max']:.6g}"
        )
    for key, label in (
        ("translation", "RPE translation (m)"),
        ("rotation_angle_deg", "RPE rotation [deg]"),
    ):
        for r in ev.rpe[key]:
            lines.append(
                f"{label:24s} delta {r.delta:g} {r.delta_unit}: rmse "
                f"{r.stats['rmse']:.6g}  mean {r.stats['mean']:.6g}  (n={r.stats['n']})"
            )
    if ev.kitti.get("available"):
        lines.append(
            f"KITTI drift: {ev.kitti['translation_pct']:.4g} %  "
            f"{ev.kitti['rotation_deg_per_m']:.4g} deg/m"
        )
    if out is not None:
        lines.append(f"report: {out / 'report.json'}")
    typer.echo("\n".join(lines))


def _read_matrix(path: Path):
    import numpy as np

    try:
        T = np.loadtxt(path, dtype=float)
    except (OSError, ValueError) as exc:
        raise InputFileError(path, f"cannot read a 4x4 matrix: {exc}") from exc
    if T.shape == (16,):
        T = T.reshape(4, 4)
    if T.shape == (3, 4):
        T = np.vstack([T, [0, 0, 0, 1]])
    if T.shape != (4, 4):
        raise InputFileError(path, f"expected a 4x4 (or 3x4) matrix, got shape {T.shape}")
    return T


def evaluate_map(
    ref_map: Annotated[Path, typer.Argument(help="Reference map (PCD/PLY/LAS/LAZ/E57).")],
    est_map: Annotated[Path, typer.Argument(help="Estimated map (PCD/PLY/LAS/LAZ/E57).")],
    thresholds: Annotated[str, typer.Option(help="Thresholds τ (m).")] = "0.2,0.1,0.08,0.05,0.01",
    icp: Annotated[bool, typer.Option(help="Refine the alignment with small_gicp first.")] = False,
    icp_method: Annotated[str, typer.Option(help="ICP | PLANE_ICP | GICP | VGICP")] = "GICP",
    icp_max_distance: Annotated[
        float, typer.Option(help="Correspondence distance (m) (N_corr, ICP).")
    ] = 1.0,
    icp_voxel: Annotated[float, typer.Option(help="Downsampling used inside ICP only (m).")] = 0.1,
    voxel: Annotated[
        float | None, typer.Option(help="Voxel-downsample both maps before scoring (m).")
    ] = None,
    init: Annotated[
        Path | None, typer.Option(help="4x4 initial transform (estimate -> reference), text.")
    ] = None,
    error_map: Annotated[
        str, typer.Option(help="Error-coloured map format: ply | pcd | none.")
    ] = "ply",
    out: Annotated[
        Path | None, typer.Option(help="Directory for report.json, plots, the error map.")
    ] = None,
    json_out: JsonOut = False,
    plots: Annotated[bool, typer.Option(help="Write the error histogram (PNG and SVG).")] = True,
) -> None:
    """Score an estimated map against a reference map: AC, COM, coverage, F-score, Chamfer."""
    from paloc.eval.options import MapEvalOptions
    from paloc.eval.report import to_json
    from paloc.eval.runner import evaluate_map_files

    opts = MapEvalOptions(
        thresholds=_floats(thresholds, "thresholds"),
        icp=icp,
        icp_method=icp_method,
        icp_max_distance=icp_max_distance,
        icp_voxel=icp_voxel,
        voxel=voxel,
        initial_transform=_read_matrix(init) if init else None,
    )
    report, mev = evaluate_map_files(
        ref_map, est_map, opts, out=out, error_map=error_map, plots=plots
    )
    if json_out:
        typer.echo(to_json(report))
        return
    lines = [
        f"estimate {mev.n_est} points, reference {mev.n_ref}, correspondences "
        f"{mev.n_corr} within {opts.icp_max_distance:g} m "
        f"(fitness {mev.n_corr / mev.n_est:.4f})" + _icp_note(mev.icp),
        f"Chamfer {mev.chamfer:.6g} m",
    ]
    for row in mev.per_threshold:
        ac = "n/a" if row["ac_m"] is None else f"{row['ac_m']:.6g} m"
        lines.append(
            f"tau {row['tau_m']:<5g} AC {ac:>12s}  COM {row['com']:.4f}  "
            f"coverage {row['coverage']:.4f}  F {row['f_score']:.4f}"
        )
    typer.echo("\n".join(lines))


def _icp_note(icp: dict | None) -> str:
    if icp is None:
        return ""
    if icp["accepted"]:
        return f", ICP refined ({icp['iterations']} iterations)"
    return f", ICP result rejected: {icp['rejected_because']} (initial transform kept)"
