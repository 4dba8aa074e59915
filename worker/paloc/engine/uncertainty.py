"""Stage 4b, an honest sigma: each pose's marginal covariance widened by what the graph's
own measurements say of it.

The marginals treat every frame's map registration as an independent measurement, so
neighbouring frames average their errors away and a pose is claimed to 1-2 mm. But the
registrations' errors are correlated from frame to frame (one map, one geometry seen from
nearly the same place, one deskew error): on a 16-beam handheld walk in a hall the final
poses of the last seconds sat 1-5 cm from registrations that were right, with a marginal
sigma of 1.6 mm, a translation NEES of 20 where 3 is honest. Where a frame's final pose and
its trusted registration disagree by a tangent offset ``d`` along the directions the
registration measures, one of the two is off by ``d`` or more: each block of the covariance
gets ``|d|^2`` added along every axis, so the reported sigma covers the disagreement (the
certification's sigma bound then reads it too).

What neither sees is an error both share: the map's own. A map whose surfaces are 1-2 cm
thick (accumulated mobile sweeps, a real street) is off the world by millimetres over whole
areas (its scanned world's mesh lies 2 mm above its ground points on average, 4.6 mm at
10-15 m), and every registration there inherits it. A frame held by a registration gets
``quality.map_error_share`` (0.1) of the map's noise (``PriorMap.noise``) on every axis: on
a TLS map of boxes 0.15 mm, on the real street 1.3 mm. Frames without a registration keep
their marginal.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from paloc.core.arrays import FloatArray
from paloc.engine.quality import FrameTrust
from paloc.engine.smoothing import Smoothed
from paloc.engine.trust import tangent


def disagreement(frame: FrameTrust, T: FloatArray, char_length: float) -> FloatArray:
    """(6,) tangent offset (gtsam order [rot, trans], body frame) from the frame's
    registration to its final pose T along the directions the registration measures;
    zeros without a registration."""
    if frame.registered is None or frame.observed is None or frame.observed.size == 0:
        return np.zeros(6)
    scale = np.array([char_length] * 3 + [1.0] * 3)
    xi = tangent(frame.registered, T) * scale
    offset: FloatArray = (frame.observed @ (frame.observed.T @ xi)) / scale
    return offset


def widened(
    smoothed: Smoothed, frames: list[FrameTrust], char_length: float, map_error: float = 0.0
) -> Smoothed:
    """``smoothed`` with each covariance widened by its disagreement, in every direction of
    its block (rotation, translation): the disagreement is a symptom of the frame's error,
    whose direction it need not share; and, where a registration held the frame, by
    ``map_error`` (m; rotation as that over ``char_length``)."""
    cov = np.array(smoothed.covariances, dtype=np.float64, copy=True)
    for k, frame in enumerate(frames[: len(cov)]):
        d = disagreement(frame, smoothed.poses[k], char_length)
        common = map_error**2 if frame.registered is not None else 0.0
        cov[k, :3, :3] += np.eye(3) * (float(d[:3] @ d[:3]) + common / char_length**2)
        cov[k, 3:, 3:] += np.eye(3) * (float(d[3:] @ d[3:]) + common)
    return replace(smoothed, covariances=cov)
