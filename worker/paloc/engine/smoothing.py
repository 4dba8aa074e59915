"""Smoothing (Fig. 3, the batch pass): the whole graph re-solved at the end, and the marginal
covariance of every pose."""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np

from paloc.engine.graph import PalocGraph


@dataclass
class Smoothed:
    poses: np.ndarray  # (N, 4, 4) body poses in the map frame
    covariances: np.ndarray  # (N, 6, 6) gtsam order [rot, trans], body tangent; NaN if failed
    info: dict  # the batch pass: iterations, errors, ms
    seconds: float
    warnings: list[str] = field(default_factory=list)


def smooth(graph: PalocGraph, frames: int, solvable: bool = True) -> Smoothed:
    """Levenberg-Marquardt over the whole graph from the ISAM2 estimate, then marginals, for
    the first ``frames`` states. ``solvable`` False (the solver failed during tracking): the
    last good ISAM2 estimate, no batch pass and no covariances."""
    t0 = time.perf_counter()
    if not solvable:
        poses = graph.poses(graph.estimate, frames)
        cov = np.full((frames, 6, 6), np.nan)
        info = {"batch": False, "fallback": "the solver failed during tracking"}
        return Smoothed(poses, cov, info, time.perf_counter() - t0, [])
    values, info = graph.smooth()
    poses = graph.poses(values, frames)
    warnings = []
    try:
        cov = graph.covariances(values, frames)
    except RuntimeError as error:  # an indeterminate direction; keep the run, flag it
        line = str(error).strip().splitlines()[0] if str(error).strip() else "failed"
        warnings.append(f"marginal covariances failed: {line}")
        cov = np.full((frames, 6, 6), np.nan)
    return Smoothed(poses, cov, info, time.perf_counter() - t0, warnings)
