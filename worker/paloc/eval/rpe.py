"""Relative pose error (RPE) over pose pairs (i, j) chosen by a delta in frames or metres.

E_ij = (Q_i⁻¹ Q_j)⁻¹ (P_i⁻¹ P_j), Q the reference, P the estimate (TUM RGB-D definition).

Pair selection (identical to evo, so numbers agree):
- frames, consecutive: i = 0, d, 2d, ... and j = i + d; all_pairs: every i with j = i + d.
- metres, consecutive: walk the path accumulating step lengths; when the sum reaches ≥ d, that
  pose closes the pair and starts the next one (no tolerance).
- metres, all_pairs: for every i, the j > i whose path distance from i is nearest to d,
  accepted if it is within ``rel_delta_tol · d``; ties go to the smaller j.
- The path is the estimate's by default (``pairs_from_reference=False``), as in evo.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from paloc.core.arrays import FloatArray, IntArray
from paloc.core.trajectory import Trajectory
from paloc.errors import ConfigError, PalocError
from paloc.eval.pose_error import relative, scalar_error
from paloc.eval.stats import statistics

DELTA_UNITS = ("f", "m")


@dataclass
class RPEResult:
    relation: str
    delta: float
    delta_unit: str
    all_pairs: bool
    pairs_from_reference: bool
    pairs: IntArray  # (K, 2) index pairs into the matched trajectories
    error: FloatArray  # (K,)
    stats: dict[str, float]


def accumulated_distance(positions: FloatArray) -> FloatArray:
    """Path length from the first pose to each pose."""
    steps = np.linalg.norm(positions[:-1] - positions[1:], axis=1)
    return np.concatenate(([0.0], np.cumsum(steps)))


def pairs_by_frames(n: int, delta: int, all_pairs: bool) -> IntArray:
    i = np.arange(max(n - delta, 0)) if all_pairs else np.arange(0, n, delta)[:-1]
    return np.column_stack([i, i + delta]).astype(int)


def pairs_by_path(positions: FloatArray, delta: float, tol: float, all_pairs: bool) -> IntArray:
    if all_pairs:
        return _all_pairs_by_path(accumulated_distance(positions), delta, tol)
    d = positions[1:] - positions[:-1]
    steps = np.sqrt(np.einsum("ij,ij->i", d, d)).tolist()
    ids = [0]
    current = 0.0
    for k, step in enumerate(steps, start=1):  # sequential by definition: the sum resets
        current += step
        if current >= delta:
            ids.append(k)
            current = 0.0
    ids_arr = np.asarray(ids, dtype=int)
    return np.column_stack([ids_arr[:-1], ids_arr[1:]])


def _all_pairs_by_path(dist: FloatArray, delta: float, tol: float) -> IntArray:
    """For each i the j > i minimising |dist[j] − dist[i] − delta| (first on ties)."""
    n = dist.size
    if n < 2:
        return np.zeros((0, 2), int)
    i = np.arange(n - 1)
    target = dist[i] + delta
    up = np.clip(np.searchsorted(dist, target, side="left"), i + 1, n - 1)
    lo = np.maximum(up - 1, i + 1)
    # dist is non-decreasing, so a run of equal values may precede `lo`: take its first index
    lo = np.maximum(np.searchsorted(dist, dist[lo], side="left"), i + 1)
    err_up = np.abs((dist[up] - dist[i]) - delta)
    err_lo = np.abs((dist[lo] - dist[i]) - delta)
    j = np.where(err_lo <= err_up, lo, up)
    err = np.minimum(err_lo, err_up)
    keep = err <= tol
    return np.column_stack([i[keep], j[keep]]).astype(int)


def select_pairs(
    traj: Trajectory, delta: float, unit: str, all_pairs: bool, rel_delta_tol: float
) -> IntArray:
    if unit == "f":
        if delta < 1 or float(delta) != int(delta):
            raise ConfigError(
                "rpe_delta", f"a delta in frames must be a positive integer, got {delta}"
            )
        return pairs_by_frames(len(traj), int(delta), all_pairs)
    if unit == "m":
        if not delta > 0:
            raise ConfigError("rpe_delta", f"a delta in metres must be > 0, got {delta}")
        return pairs_by_path(traj.positions, float(delta), float(delta) * rel_delta_tol, all_pairs)
    raise ConfigError("rpe_unit", f"unknown delta unit {unit!r}; choose f (frames) or m (metres)")


def rpe(
    ref: Trajectory,
    est: Trajectory,
    relation: str = "translation",
    delta: float = 1,
    delta_unit: str = "f",
    all_pairs: bool = False,
    pairs_from_reference: bool = False,
    rel_delta_tol: float = 0.1,
) -> RPEResult:
    return rpe_relations(
        ref, est, (relation,), delta, delta_unit, all_pairs, pairs_from_reference, rel_delta_tol
    )[relation]


def rpe_relations(
    ref: Trajectory,
    est: Trajectory,
    relations: tuple[str, ...],
    delta: float = 1,
    delta_unit: str = "f",
    all_pairs: bool = False,
    pairs_from_reference: bool = False,
    rel_delta_tol: float = 0.1,
) -> dict[str, RPEResult]:
    """RPE for several relations over one set of pairs: the error poses are computed once."""
    if len(ref) != len(est):
        raise ValueError(f"RPE needs matched poses, got {len(ref)} vs {len(est)}")
    base = ref if pairs_from_reference else est
    pairs = select_pairs(base, delta, delta_unit, all_pairs, rel_delta_tol)
    if len(pairs) == 0:
        which = "reference" if pairs_from_reference else "estimate"
        raise PalocError(
            f"RPE delta {delta:g} {delta_unit} gives no pose pairs on the {which} "
            f"({len(base)} matched poses, path length {base.path_length:.3f} m); "
            "use a smaller delta"
        )
    R, t = relative_errors(ref, est, pairs)
    out = {}
    for relation in relations:
        error = scalar_error(R, t, relation)
        out[relation] = RPEResult(
            relation,
            float(delta),
            delta_unit,
            all_pairs,
            pairs_from_reference,
            pairs,
            error,
            statistics(error),
        )
    return out


def relative_errors(
    ref: Trajectory, est: Trajectory, pairs: IntArray
) -> tuple[FloatArray, FloatArray]:
    """Error poses (R (K,3,3), t (K,3)) for given index pairs; shared with KITTI drift."""
    R_ref, R_est = ref.rotation_matrices(), est.rotation_matrices()
    i, j = pairs[:, 0], pairs[:, 1]
    Rq, tq = relative(R_ref[i], ref.positions[i], R_ref[j], ref.positions[j])
    Rp, tp = relative(R_est[i], est.positions[i], R_est[j], est.positions[j])
    return relative(Rq, tq, Rp, tp)
