"""Level of detail for large maps: fine near the trajectory, coarser further away.

A browser with software WebGL draws a few hundred thousand points at interactive rates, not
millions, and what a user inspects is the map around the trajectory. So the map is split into
rings by distance to the (subsampled) trajectory, and each ring is voxel-downsampled with a
voxel that doubles from ring to ring; the base voxel is grown until the whole map fits the
point budget. Deterministic, like ``bounded_downsample`` (same points in the same order).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

RING_FACTORS = (1.0, 2.0, 4.0)  # voxel of each ring relative to the nearest one


@dataclass
class LodInfo:
    voxel: float = 0.0  # voxel of the nearest ring (0: the map fitted the budget as it was)
    radius: float = 0.0  # m: outer radius of the nearest ring (the next ends at 3x)
    ring_points: list[int] = field(default_factory=list)  # points kept per ring, nearest first


def ring_index(points: np.ndarray, anchors: np.ndarray, radius: float) -> np.ndarray:
    """0 within ``radius`` of an anchor, 1 within 3x, else 2."""
    from scipy.spatial import cKDTree

    tree = cKDTree(anchors)
    d, _ = tree.query(points, k=1, distance_upper_bound=3.0 * radius, workers=1)
    return np.where(d < radius, 0, np.where(np.isfinite(d), 1, 2))


def _voxel(points: np.ndarray, size: float) -> np.ndarray:
    import small_gicp

    if not len(points):
        return points
    return np.asarray(small_gicp.voxelgrid_sampling(points, size, num_threads=1).points())[:, :3]


def lod_downsample(
    points: np.ndarray,
    anchors: np.ndarray,
    max_points: int,
    radius: float,
    voxel: float = 0.03,
    max_passes: int = 8,
) -> tuple[np.ndarray, LodInfo]:
    """At most ``max_points`` of ``points``, densest within ``radius`` of ``anchors``."""
    if max_points <= 0:
        raise ValueError(f"max_points must be positive, got {max_points}")
    if len(points) <= max_points:
        return points, LodInfo(ring_points=[len(points)])
    anchors = anchors[:: max(1, len(anchors) // 2000)]
    rings = ring_index(points, anchors, radius)
    parts = [points[rings == i] for i in range(len(RING_FACTORS))]
    out: list[np.ndarray] = []
    for _ in range(max_passes):
        out = [_voxel(p, voxel * f) for p, f in zip(parts, RING_FACTORS, strict=True)]
        count = sum(len(o) for o in out)
        if count <= max_points:
            break
        voxel *= 1.05 * float(np.sqrt(count / max_points))
    kept = np.vstack(out)
    if len(kept) > max_points:  # degenerate shapes (a line of points) shrink slowly
        kept = kept[:: int(np.ceil(len(kept) / max_points))]
    return kept, LodInfo(voxel, radius, [len(o) for o in out])
