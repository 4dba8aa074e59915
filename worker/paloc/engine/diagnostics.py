"""Per-frame diagnostics rows (``diagnostics.csv``) and the run's summary of them.

A row per scan: the map factor's mode and why, its fit, the degeneracy test's spectrum and
counts, the trust test and the tracking state, the stillness test, the certification (status,
reason, the check at the final pose, the position sigma), and the time each stage took.
"""

from __future__ import annotations

import time
from typing import TYPE_CHECKING, Any, TypeAlias

import numpy as np

if TYPE_CHECKING:
    from paloc.engine.imu_outliers import ImuOutliers
    from paloc.engine.map_factor import MapMatch
    from paloc.engine.quality import Quality

# a row of diagnostics.csv, or an event of run.json: columns of mixed types, written as they are
Row: TypeAlias = dict[str, Any]

MAP_MODES = ("full", "partial", "skipped", "scan_skipped")
STAGES = ("ms_deskew_odom", "ms_map", "ms_graph", "ms_total")


def elapsed_ms(t0: float) -> float:
    """Milliseconds since ``t0`` (``time.perf_counter``): a stage's column."""
    return (time.perf_counter() - t0) * 1e3


def map_row(m: MapMatch) -> Row:
    """The map factor's columns of a frame's row."""
    row: Row = {
        "map_mode": m.mode,
        "map_reason": m.reason,
        "inliers": m.inliers,
        "fitness": round(m.fitness, 4),
        "residual": "" if m.mode == "skipped" else round(m.residual, 5),
    }
    d = m.degeneracy
    if d is not None:
        row.update({f"eig{i}": f"{v:.5g}" for i, v in enumerate(d.eigenvalues)})
        row.update(
            d_e=f"{d.d_e:.5g}",
            n_x=int(d.counts[0]),
            n_y=int(d.counts[1]),
            n_z=int(d.counts[2]),
            s_x=round(float(d.ratios[0]), 4),
            s_y=round(float(d.ratios[1]), 4),
            s_z=round(float(d.ratios[2]), 4),
            flagged_axes="".join(d.axis_flags),
            kept_rank=d.kept_rank,
        )
    return row


def map_modes(rows: list[Row]) -> dict[str, int]:
    """How many scans had each map-factor mode."""
    modes = [r.get("map_mode") for r in rows]
    return {m: modes.count(m) for m in MAP_MODES}


def stage_means(rows: list[Row]) -> dict[str, float]:
    """Mean milliseconds per frame of each stage."""
    return {
        name: float(np.mean([r[name] for r in rows if name in r])) if rows else 0.0
        for name in STAGES
    }


def coverage_warning(rows: list[Row], frames: int) -> str | None:
    skipped = map_modes(rows)["skipped"]
    if frames and skipped > 0.5 * frames:
        return (
            f"map factor skipped on {skipped} of {frames} frames: does the map cover the sequence?"
        )
    return None


def imu_outliers(found: ImuOutliers | None, rows: list[Row]) -> Row | None:
    """``run.json["imu_outliers"]``: the IMU stream's saturated and spiking samples and the
    frames whose interval holds any (``imu_flagged``); None when they were not looked for."""
    if found is None:
        return None
    affected = sum(1 for r in rows if (r.get("imu_flagged") or 0) > 0)
    return {**found.summary(), "frames_affected": affected}


def add_quality(rows: list[Row], quality: Quality) -> None:
    """Each frame's certification into its row: status, reason, the check at the final pose
    (its fit, its offset from the registration) and the marginal position sigma."""
    for row in rows:
        k = row.get("frame", -1)
        if not 0 <= k < len(quality.status):
            continue
        c = quality.checks[k]
        row.update(
            status=quality.status[k],
            status_reason=quality.reasons[k],
            final_fitness=round(c.fitness, 4),
            final_offset_m=_round(c.offset_trans, 5),
            final_offset_rad=_round(c.offset_rot, 6),
            sigma_m=_round(float(quality.sigma[k]), 5),
        )


def _round(v: float, digits: int) -> float | str:
    return "" if not np.isfinite(v) else round(v, digits)
