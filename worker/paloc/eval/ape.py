"""Absolute pose error (APE/ATE) of matched, already aligned poses.

E_i = P_i⁻¹ Q_i with P the estimate and Q the reference (Kümmerle et al.; as evo). Its
translation norm equals ‖p_est − p_ref‖ because rotations keep lengths; that difference is
also reported per axis (signed, in the reference frame) so a constant offset is visible.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from paloc.core.arrays import FloatArray
from paloc.core.trajectory import Trajectory
from paloc.eval.pose_error import relative, scalar_error
from paloc.eval.stats import statistics


@dataclass
class APEResult:
    relation: str
    error: FloatArray  # (N,) per matched pose
    stats: dict[str, float]


def ape(ref: Trajectory, est: Trajectory, relation: str = "translation") -> APEResult:
    return ape_relations(ref, est, (relation,))[relation]


def ape_relations(
    ref: Trajectory, est: Trajectory, relations: tuple[str, ...]
) -> dict[str, APEResult]:
    """APE for several relations: the error poses, if any relation needs them, computed once."""
    if len(ref) != len(est):
        raise ValueError(f"APE needs matched poses, got {len(ref)} vs {len(est)}")
    error_poses = None
    out = {}
    for relation in relations:
        if relation == "translation":
            error = np.linalg.norm(est.positions - ref.positions, axis=1)
        else:
            if error_poses is None:
                error_poses = relative(
                    est.rotation_matrices(), est.positions, ref.rotation_matrices(), ref.positions
                )
            error = scalar_error(*error_poses, relation)
        out[relation] = APEResult(relation, error, statistics(error))
    return out


def ape_per_axis(ref: Trajectory, est: Trajectory) -> dict[str, dict[str, float]]:
    """Statistics of the signed position difference est − ref along x, y, z."""
    diff = est.positions - ref.positions
    return {axis: statistics(diff[:, k]) for k, axis in enumerate("xyz")}
