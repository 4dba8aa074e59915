"""Estimate an unknown clock offset between estimate and reference: the one minimising ATE.

For a candidate offset o the estimate's positions are linearly interpolated at the reference
stamps minus o (inside the estimate's span only), the chosen alignment is applied (SE(3) when
the choice is ``origin``), and the translational ATE rmse is computed. A coarse sweep over
[-search, +search] finds the basin and a bounded scalar minimisation refines it
(interpolation makes the cost continuous in o; nearest-stamp association would not).
Convention as evo's ``--t_offset``: the offset is added to the estimate's stamps.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from paloc.core.trajectory import Trajectory
from paloc.errors import PalocError
from paloc.eval.alignment import umeyama


@dataclass
class OffsetEstimate:
    offset: float
    ate_rmse: float
    n_used: int
    search_s: float
    coarse_step_s: float

    def to_dict(self) -> dict[str, Any]:
        return {
            "offset_s": self.offset,
            "ate_rmse_m": self.ate_rmse,
            "n_used": self.n_used,
            "search_s": self.search_s,
            "coarse_step_s": self.coarse_step_s,
        }


def _ate_at(ref: Trajectory, est: Trajectory, offset: float, align: str) -> tuple[float, int]:
    t = ref.timestamps - offset
    inside = (t >= est.timestamps[0]) & (t <= est.timestamps[-1])
    n = int(inside.sum())
    if n < 3:
        return np.inf, n
    p_est = np.column_stack(
        [np.interp(t[inside], est.timestamps, est.positions[:, k]) for k in range(3)]
    )
    p_ref = ref.positions[inside]
    if align in ("se3", "sim3", "origin"):
        # origin alignment needs orientations, which are not interpolated here: use the
        # rigid best fit instead, which is what an unknown frame calls for anyway
        try:
            R, tr, c = umeyama(p_est, p_ref, with_scale=align == "sim3")
        except PalocError:
            return np.inf, n
        p_est = c * p_est @ R.T + tr
    return float(np.sqrt(np.mean(np.sum((p_est - p_ref) ** 2, axis=1)))), n


def estimate_time_offset(
    ref: Trajectory,
    est: Trajectory,
    align: str = "none",
    search_s: float = 1.0,
    coarse_step_s: float | None = None,
    min_overlap: float = 0.5,
) -> OffsetEstimate:
    """Offset in [-search_s, search_s] minimising ATE; candidates must keep ≥ min_overlap."""
    from scipy.optimize import minimize_scalar  # 0.2 s to import: only when asked for

    if len(ref) < 3 or len(est) < 3:
        raise PalocError(
            f"time offset estimation needs ≥ 3 poses each, got {len(ref)} "
            f"reference and {len(est)} estimate poses"
        )
    if coarse_step_s is None:
        dt = float(np.median(np.diff(est.timestamps)))
        coarse_step_s = max(dt / 2, search_s / 400)
    grid = np.arange(-search_s, search_s + coarse_step_s / 2, coarse_step_s)
    sweep = [_ate_at(ref, est, o, align) for o in grid]
    # ATE over a sliver of overlap can be tiny by chance: demand a share of the best overlap
    need = max(3, int(np.ceil(min_overlap * max(n for _, n in sweep))))
    costs = np.array([ate if n >= need else np.inf for ate, n in sweep])
    if not np.isfinite(costs).any():
        raise PalocError(
            f"time offset: no offset in ±{search_s:g} s overlaps enough poses; reference spans "
            f"{ref.span_text()}, estimate spans {est.span_text()}"
        )
    k = int(np.argmin(costs))
    lo, hi = grid[max(k - 1, 0)], grid[min(k + 1, len(grid) - 1)]
    res = minimize_scalar(
        lambda o: _ate_cost(ref, est, o, align, need),
        bounds=(lo, hi),
        method="bounded",
        options={"xatol": 1e-5},
    )
    best = float(res.x) if res.fun <= costs[k] else float(grid[k])
    ate, n = _ate_at(ref, est, best, align)
    return OffsetEstimate(best, ate, n, search_s, float(coarse_step_s))


def _ate_cost(ref: Trajectory, est: Trajectory, offset: float, align: str, need: int) -> float:
    ate, n = _ate_at(ref, est, offset, align)
    return ate if n >= need else np.inf
