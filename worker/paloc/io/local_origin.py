"""A local origin for maps and trajectories far from (0, 0, 0), as georeferenced (UTM) ones are.

At x ≈ 5·10⁵ m, y ≈ 5·10⁶ m float32 steps are 0.03-0.5 m, voxel keys packed in 21 bits per
axis overflow, and a rotation about the far-away zero turns a micro-radian into metres. So the
engine, the map metrics and the viewer work relative to an origin: zero within ``FAR_M`` of
zero (local maps and everything simulated are unchanged), else the points' mean rounded to
100 m, which keeps voxel grids aligned and shown coordinates readable. Whatever is written
out is in the map's own frame again.
"""

from __future__ import annotations

import numpy as np

FAR_M = 1e4  # float32 steps are 1 mm at 1.6·10⁴ m: beyond this a local frame is needed


def local_origin(points: np.ndarray, limit: float = FAR_M) -> np.ndarray:
    """(3,) float64: zero if every coordinate is within ``limit`` m, else the mean to 100 m."""
    points = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    if len(points) == 0 or np.abs(points).max() < limit:
        return np.zeros(3)
    return np.round(points.mean(axis=0), -2)


def float32_step(coordinate: float) -> float:
    """The spacing of float32 numbers at ``coordinate`` (m): the best a float32 map can do."""
    return float(np.spacing(np.float32(abs(coordinate))))


def shift_pose(T: np.ndarray, offset: np.ndarray) -> np.ndarray:
    """Pose(s) (4, 4) or (N, 4, 4) with ``offset`` added to the translation (a copy)."""
    out = np.array(T, dtype=np.float64)
    out[..., :3, 3] += offset
    return out
