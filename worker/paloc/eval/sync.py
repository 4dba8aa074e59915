"""Association of two trajectories by timestamp (nearest neighbour in time within ``max_diff``).

The rule is the one evo uses, so pose pairs are identical: walk the trajectory with fewer
poses, and for each of its stamps take the nearest stamp of the other one (after adding
``offset`` to the estimate's stamps); ties go to the earlier stamp; pairs farther apart than
``max_diff`` are dropped. Vectorised with ``searchsorted``. A pose of the longer trajectory may
be matched twice when the shorter one is denser in places (also as evo). Repeated stamps are
kept as evo keeps them: in the shorter trajectory each copy is paired, in the longer one a
stamp before the copies gets the first, one at or after them the last; how many each input
had is in the summary.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from paloc.core.arrays import FloatArray, IntArray
from paloc.core.trajectory import Trajectory
from paloc.errors import PalocError


class AssociationError(PalocError):
    """Too few poses matched; the message states counts, spans and the settings used."""


@dataclass
class Association:
    ref: Trajectory  # matched reference poses, in time order
    est: Trajectory  # matched estimate poses (their own, unshifted stamps)
    ref_index: IntArray  # indices into the original reference (nearest pose if interpolated)
    est_index: IntArray  # indices into the original estimate (nearest pose if interpolated)
    max_diff: float
    offset: float  # seconds added to the estimate's stamps before matching
    n_ref: int
    n_est: int
    method: str = "nearest"  # or "interpolate"
    repeated_ref: int = 0  # poses of the reference whose stamp repeats the previous one
    repeated_est: int = 0

    @property
    def n_matched(self) -> int:
        return int(self.ref_index.shape[0])

    @property
    def time_diff(self) -> FloatArray:
        """est stamp + offset - ref stamp, per matched pair."""
        return self.est.timestamps + self.offset - self.ref.timestamps

    def summary(self) -> dict[str, Any]:
        dt = np.abs(self.time_diff)
        return {
            "matched": self.n_matched,
            "reference_poses": self.n_ref,
            "estimate_poses": self.n_est,
            "repeated_stamps": {"reference": self.repeated_ref, "estimate": self.repeated_est},
            "max_diff_s": self.max_diff,
            "offset_s": self.offset,
            "method": self.method,
            "abs_time_diff_max_s": float(dt.max()) if dt.size else None,
            "abs_time_diff_mean_s": float(dt.mean()) if dt.size else None,
        }


def matching_indices(
    short: FloatArray, long: FloatArray, max_diff: float
) -> tuple[IntArray, IntArray]:
    """For each stamp of ``short``: nearest of sorted ``long`` within max_diff (ties: earlier)."""
    if short.size == 0 or long.size == 0:
        return np.zeros(0, int), np.zeros(0, int)
    upper = np.minimum(np.searchsorted(long, short, side="right"), long.size - 1)
    diff_ub = long[upper] - short
    lower = upper - 1
    diff_lb = np.where(upper > 0, short - long[np.maximum(lower, 0)], np.inf)
    take_upper = (diff_ub <= max_diff) & (diff_ub < diff_lb)
    take_lower = ~take_upper & (diff_lb <= max_diff) & (diff_lb <= diff_ub)
    in_range = (short >= long[0] - max_diff) & (short <= long[-1] + max_diff)
    keep = in_range & (take_upper | take_lower)
    best = np.where(take_upper, upper, lower)
    return np.flatnonzero(keep), best[keep]


SYNC_METHODS = ("nearest", "interpolate")


def associate(
    ref: Trajectory,
    est: Trajectory,
    max_diff: float = 0.01,
    offset: float = 0.0,
    min_matches: int = 1,
    method: str = "nearest",
) -> Association:
    """Pair reference and estimate poses; raise with counts and spans if < ``min_matches``.

    ``interpolate`` pairs the same poses, then replaces the matched poses of the trajectory
    with more poses by its interpolation at the other one's stamps (evo's
    ``SyncMethod.interpolation``), so no pair carries a time difference.
    """
    if not max_diff >= 0:
        raise PalocError(f"t_max_diff: must be >= 0 s, got {max_diff}")
    if method not in SYNC_METHODS:
        raise PalocError(f"sync: unknown method {method!r}; choose one of {SYNC_METHODS}")
    est_longer = len(est) > len(ref)
    if est_longer:
        i_ref, i_est = matching_indices(ref.timestamps, est.timestamps + offset, max_diff)
    else:
        i_est, i_ref = matching_indices(est.timestamps, ref.timestamps - offset, max_diff)
    if i_ref.size < min_matches:
        hint = "".join(
            f"; the {name} stamps are 0, 1, 2, ... (KITTI without a times file?)"
            for name, tr in (("reference", ref), ("estimate", est))
            if len(tr) > 1 and np.array_equal(tr.timestamps, np.arange(len(tr)))
        )
        raise AssociationError(
            f"matched {i_ref.size} of {min(len(ref), len(est))} poses with max_diff {max_diff:g} s"
            f" and offset {offset:g} s (need at least {min_matches}); reference spans "
            f"{ref.span_text()}, estimate spans {est.span_text()}{hint}"
        )
    ref_m, est_m = ref.subset(i_ref), est.subset(i_est)
    if method == "interpolate":
        if est_longer:
            est_m = est.interpolate(ref_m.timestamps - offset)
        else:
            ref_m = ref.interpolate(est_m.timestamps + offset)
    return Association(
        ref_m,
        est_m,
        i_ref,
        i_est,
        float(max_diff),
        float(offset),
        len(ref),
        len(est),
        method,
        ref.repeated_stamps,
        est.repeated_stamps,
    )
