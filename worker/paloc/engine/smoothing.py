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


def smooth(graph: PalocGraph) -> Smoothed:
    """Levenberg-Marquardt over the whole graph from the ISAM2 estimate, then marginals."""
    t0 = time.perf_counter()
    values, info = graph.smooth()
    poses = graph.poses(values)
    warnings = []
    try:
        cov = graph.covariances(values)
    except RuntimeError as error:  # an indeterminate direction; keep the run, flag it
        warnings.append(f"marginal covariances failed: {error}")
        cov = np.full((len(poses), 6, 6), np.nan)
    return Smoothed(poses, cov, info, time.perf_counter() - t0, warnings)
