"""The graph's segments after tracking: a batch pass and marginal covariances, each on its own.

A numerical failure that stabilising cannot fix closes the current segment (``graph``); the
frames after it are a new segment with priors of their own, so each is smoothed and has its
covariances computed alone. A batch pass that fails, or ends worse than it started, keeps
the online estimate: the run never ends on it.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import gtsam
import numpy as np
from gtsam.symbol_shorthand import X

from paloc.core.arrays import FloatArray
from paloc.engine.config import GraphConfig
from paloc.engine.solver_failures import check_finite, describe


@dataclass
class Segment:
    """A closed part of the graph, solved on its own: the frames from ``first`` up to the
    next segment's first, its factors, and their estimate (the last good one while
    tracking, the batch pass's after smoothing). It may hold states of the frame the next
    segment starts at; those are the next segment's."""

    first: int
    graph: gtsam.NonlinearFactorGraph
    values: gtsam.Values


def isam2_params(gc: GraphConfig, factorization: str | None = None) -> gtsam.ISAM2Params:
    """ISAM2's parameters from the configuration (``factorization`` overrides its own)."""
    params = gtsam.ISAM2Params()
    params.setRelinearizeThreshold(gc.relinearize_threshold)
    params.relinearizeSkip = gc.relinearize_skip
    if (factorization or gc.factorization) == "qr":
        params.factorization = gtsam.ISAM2Params.Factorization.QR
    return params


def smooth_segments(parts: list[Segment], gc: GraphConfig) -> dict[str, Any]:
    """Batch Levenberg-Marquardt over each segment, started from its online estimate, which
    the result replaces (``values``). ``info["fallback"]`` says which kept their start."""
    info: dict[str, Any] = {"batch": True, "error_before": 0.0, "iterations": 0, "error_after": 0.0}
    fallbacks: list[str] = []
    for i, seg in enumerate(parts):
        seg.values, why = smooth_segment(seg, gc, info)
        if why:
            fallbacks.append((f"segment {i}: " if len(parts) > 1 else "") + why)
    if len(parts) > 1:
        info["segments"] = len(parts)
    if fallbacks:
        info["fallback"] = "; ".join(fallbacks)
    return info


def smooth_segment(seg: Segment, gc: GraphConfig, info: dict[str, Any]) -> tuple[gtsam.Values, str]:
    """One segment's batch pass: (its values, why it kept its start, or "")."""
    start = seg.values
    if seg.graph.size() == 0:
        return start, ""
    before = float(seg.graph.error(start))
    info["error_before"] += before
    try:
        opt = gtsam.LevenbergMarquardtOptimizer(seg.graph, start, _lm_params(gc))
        result = opt.optimize()
        check_finite(result, list(result.keys()))
        after = float(seg.graph.error(result))
        info["iterations"] += int(opt.iterations())
    except RuntimeError as error:
        info["error_after"] += before
        return start, f"the batch pass failed ({describe(error)}); ISAM2 estimate kept"
    if not after <= before:
        info["error_after"] += before
        return start, "the batch pass raised the error; ISAM2 estimate kept"
    info["error_after"] += after
    return result, ""


def _lm_params(gc: GraphConfig) -> gtsam.LevenbergMarquardtParams:
    params = gtsam.LevenbergMarquardtParams()
    params.setMaxIterations(gc.batch_max_iterations)
    if gc.factorization == "qr":
        params.setLinearSolverType("MULTIFRONTAL_QR")
    return params


def covariances(
    parts: list[tuple[int, int, Segment]], n: int, gc: GraphConfig
) -> tuple[FloatArray, list[str]]:
    """(n, 6, 6) marginal pose covariances, gtsam order [rot, trans], body tangent, of each
    segment (first frame, end frame, segment) on its own; a segment whose marginals cannot
    be computed is NaN, and the warnings say so."""
    cov = np.full((n, 6, 6), np.nan)
    warnings = []
    for first, end, seg in parts:
        frames = range(first, min(end, n))
        if not frames:
            continue
        try:
            cov[first : frames.stop] = marginals(seg, frames, gc)
        except RuntimeError as error:
            where = f" (frames {first}-{frames.stop - 1})" if len(parts) > 1 else ""
            warnings.append(f"marginal covariances failed{where}: {describe(error)}")
    return cov, warnings


def marginals(seg: Segment, frames: range, gc: GraphConfig) -> FloatArray:
    """(len(frames), 6, 6) marginal pose covariances: gtsam's ``Marginals`` (Cholesky),
    else, where its elimination calls the system indeterminate, a QR-eliminated ISAM2 at
    the same estimate. Raises when neither gives finite ones."""
    try:
        result = gtsam.Marginals(seg.graph, seg.values)
        return np.stack([result.marginalCovariance(X(k)) for k in frames])
    except RuntimeError:
        isam = gtsam.ISAM2(isam2_params(gc, "qr"))
        isam.update(seg.graph, seg.values)
        out = np.stack([isam.marginalCovariance(X(k)) for k in frames])
        if not np.all(np.isfinite(out)):
            raise RuntimeError("non-finite marginal covariance") from None
        return out
