"""Downsample a cloud to at most a given number of points, so a scene file stays a few MB
whatever the size of the survey map.

The voxel is grown, not guessed once: on surfaces the point count falls roughly with the
square of the voxel size, so each pass scales the voxel by sqrt(count / target) and runs on
the previous (smaller) result, which converges in one or two passes. small_gicp's voxel grid
runs single-threaded on purpose: it is then deterministic (same points in the same order, so
a recording is reproducible) and still several times faster than open3d's.
"""

from __future__ import annotations

import numpy as np


def bounded_downsample(
    points: np.ndarray, max_points: int, voxel: float = 0.05, max_passes: int = 6
) -> tuple[np.ndarray, float]:
    """(points with len <= ``max_points``, voxel used; 0.0 if no downsampling was needed)."""
    if max_points <= 0:
        raise ValueError(f"max_points must be positive, got {max_points}")
    if len(points) <= max_points:
        return points, 0.0
    import small_gicp

    out = points
    for _ in range(max_passes):
        out = np.asarray(small_gicp.voxelgrid_sampling(out, voxel, num_threads=1).points())[:, :3]
        if len(out) <= max_points:
            return out, voxel
        voxel *= 1.05 * float(np.sqrt(len(out) / max_points))
    stride = int(np.ceil(len(out) / max_points))  # degenerate shapes (a line of points)
    return out[::stride], voxel
