"""A scan as the registration sees it: voxel centroids weighted by their point counts."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from paloc.core.arrays import FloatArray, IntArray


@dataclass
class ScanCells:
    """Voxel centroids of a scan, with the count and covariance of the points in each voxel.

    A centroid is weighted in the registration by its count: with equal weights, centroids
    are biased wherever a voxel boundary runs just in front of or behind a surface, since the
    thin cell holds one tail of the range noise and sits centimetres off the surface with the
    same say as the full cell beside it (1-3 mrad of roll on a low-mounted 16-beam sensor
    1.5 m from a wall, with a sign that flipped with the voxel size); weighted by count, the
    centroids sum to the raw points again. A voxel across a floor-wall corner has a centroid
    on neither surface; its points spread far along the matched normal, and it loses weight
    (``spread_max``: range noise gives ~0.03 m at most, a voxel across a floor-wall corner
    0.07-0.1 m).
    """

    points: FloatArray  # (M, 3)
    counts: FloatArray  # (M,)
    covs: FloatArray  # (M, 3, 3)

    @classmethod
    def of(cls, points: np.ndarray, voxel: float) -> ScanCells:
        """One sort by voxel key, then segment sums of the points and their products."""
        pts = np.asarray(points, dtype=np.float64)[:, :3]
        cells = np.floor(pts / voxel).astype(np.int64) + (1 << 20)  # 21 bits per axis
        key = (cells[:, 0] << 42) | (cells[:, 1] << 21) | cells[:, 2]
        order = np.argsort(key)
        key = key[order]
        starts = np.flatnonzero(np.r_[True, key[1:] != key[:-1]])
        p = pts[order]
        counts = np.diff(np.r_[starts, len(p)]).astype(np.float64)
        mean = np.add.reduceat(p, starts, axis=0) / counts[:, None]
        i, j = np.triu_indices(3)
        second = np.add.reduceat(p[:, i] * p[:, j], starts, axis=0) / counts[:, None]
        upper = second - mean[:, i] * mean[:, j]
        covs = np.empty((len(counts), 3, 3))
        covs[:, i, j] = upper
        covs[:, j, i] = upper
        return cls(mean, counts, covs)

    @classmethod
    def single(cls, points: np.ndarray) -> ScanCells:
        """Every point its own cell (equal weights)."""
        pts = np.asarray(points, dtype=np.float64)[:, :3]
        return cls(pts, np.ones(len(pts)), np.zeros((len(pts), 3, 3)))

    def __len__(self) -> int:
        return len(self.points)

    def take(self, index: IntArray) -> ScanCells:
        return ScanCells(self.points[index], self.counts[index], self.covs[index])

    def weights(
        self, index: IntArray, normals_body: FloatArray, spread_max: float = 0.05
    ) -> FloatArray:
        """Weights of cells ``index`` matched to these normals, mean 1."""
        spread = np.einsum("ni,nij,nj->n", normals_body, self.covs[index], normals_body)
        w = self.counts[index] * np.minimum(1.0, spread_max**2 / np.maximum(spread, 1e-12))
        weights: FloatArray = w / max(float(w.mean()), 1e-12) if len(w) else w
        return weights
