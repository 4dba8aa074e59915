"""KITTI-style drift: translational error in % and rotational error in deg/m over sub-paths.

Definition (KITTI odometry devkit): start frames every ``step`` poses; for each length L in
``lengths`` the end frame is the first pose whose reference path distance from the start
exceeds L; the error pose E = (Q_i⁻¹ Q_j)⁻¹ (P_i⁻¹ P_j) gives t_err = ‖t_E‖ / L and
r_err = angle(R_E) / L. Reported: the mean over all sub-paths (t in %, r in deg/m) and per L.
Distances come from the reference, so the set of sub-paths does not depend on the estimate.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from paloc.core.trajectory import Trajectory
from paloc.eval.pose_error import scalar_error
from paloc.eval.rpe import accumulated_distance, relative_errors

KITTI_LENGTHS = (100.0, 200.0, 300.0, 400.0, 500.0, 600.0, 700.0, 800.0)


def kitti_drift(
    ref: Trajectory, est: Trajectory, lengths: tuple[float, ...] = KITTI_LENGTHS, step: int = 10
) -> dict[str, Any]:
    """Drift of matched poses; ``available`` is False when the path is shorter than min(L)."""
    dist = accumulated_distance(ref.positions)
    first = np.arange(0, len(ref), step)
    per_length = {}
    t_all, r_all = [], []
    for L in lengths:
        last = np.searchsorted(dist, dist[first] + L, side="right")
        ok = last < len(ref)
        if not ok.any():
            continue
        pairs = np.column_stack([first[ok], last[ok]])
        R, t = relative_errors(ref, est, pairs)
        t_err = scalar_error(R, t, "translation") / L
        r_err = scalar_error(R, t, "rotation_angle_deg") / L
        per_length[f"{L:g}"] = {
            "n": int(ok.sum()),
            "translation_pct": float(100 * t_err.mean()),
            "rotation_deg_per_m": float(r_err.mean()),
        }
        t_all.append(t_err)
        r_all.append(r_err)
    if not t_all:
        return {
            "available": False,
            "reason": f"reference path {dist[-1]:.1f} m is shorter "
            f"than the shortest sub-path {min(lengths):g} m",
            "lengths_m": list(lengths),
            "step_frames": step,
        }
    t_cat, r_cat = np.concatenate(t_all), np.concatenate(r_all)
    return {
        "available": True,
        "translation_pct": float(100 * t_cat.mean()),
        "rotation_deg_per_m": float(r_cat.mean()),
        "n_subpaths": int(t_cat.size),
        "lengths_m": list(lengths),
        "step_frames": step,
        "per_length": per_length,
    }
