"""Smoothing (Fig. 3, the batch pass): the whole graph re-solved at the end, segment by segment,
and the marginal covariance of every pose."""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Any

from paloc.core.arrays import FloatArray
from paloc.engine.graph import PalocGraph


@dataclass
class Smoothed:
    poses: FloatArray  # (N, 4, 4) body poses in the map frame
    covariances: FloatArray  # (N, 6, 6) gtsam order [rot, trans], body tangent; NaN if failed
    info: dict[str, Any]  # the batch pass: iterations, errors, ms
    seconds: float
    warnings: list[str] = field(default_factory=list)


def smooth(graph: PalocGraph, frames: int) -> Smoothed:
    """Levenberg-Marquardt over each segment of the graph from its ISAM2 estimate, then the
    marginals, for the first ``frames`` states; a segment whose marginals fail is NaN (its
    frames are not certified), with a warning."""
    t0 = time.perf_counter()
    info = graph.smooth()
    poses = graph.poses(frames)
    cov, warnings = graph.covariances(frames)
    return Smoothed(poses, cov, info, time.perf_counter() - t0, warnings)
