"""Where a scanned world can be walked: a 0.1 m raster round the scanner, computed once.

Checking a drawn loop exactly (smoothed path, rays down every 0.1 m, vertices near every
sample) costs ~20 ms; real data leaves little room (a single sweep has a hole of ~5 m radius
under the scanner, parked cars and trees around it), so most drawn loops fail and the exact
check would be run thousands of times. The raster holds, per cell, the ground (the lowest
surface), whether a real point supports it, whether it steps from its neighbours, and the
horizontal distance to the nearest mesh vertex in the body's band above the ground; drawn
loops are screened against it in microseconds and only a survivor is checked exactly.
"""

from __future__ import annotations

import numpy as np
from scipy.ndimage import distance_transform_edt
from scipy.spatial import cKDTree

from paloc.sim.scanned.ground import Ground

CELL = 0.1  # m


class FreeSpace:
    def __init__(
        self,
        ground: Ground,
        points: np.ndarray,
        support: cKDTree,
        centre: np.ndarray,
        reach: float,
        band: tuple[float, float],
        max_gap: float,
        max_step: float,
    ):
        """``points``: mesh vertices (and centroids); ``band``: heights above the ground that
        block; ``max_gap``: farthest real point under supported ground; ``max_step``: largest
        ground step between neighbouring cells."""
        n = int(np.ceil(reach / CELL))
        self.origin = np.asarray(centre[:2], dtype=np.float64) - n * CELL
        self.shape = (2 * n, 2 * n)
        i, j = np.meshgrid(np.arange(2 * n), np.arange(2 * n), indexing="ij")
        x = self.origin[0] + (i + 0.5) * CELL
        y = self.origin[1] + (j + 0.5) * CELL
        z = ground(x.ravel(), y.ravel()).reshape(self.shape)
        has = np.isfinite(z)
        gap = np.full(self.shape, np.inf)
        gap[has] = support.query(np.column_stack([x[has], y[has], z[has]]))[0]
        # heights where there is no ground: the nearest ground cell's
        _, (ni, nj) = distance_transform_edt(~has, return_indices=True)
        zf = z[ni, nj] if has.any() else np.zeros(self.shape)
        ci = np.floor((points[:, :2] - self.origin) / CELL).astype(np.int64)
        inside = np.all((ci >= 0) & (ci < 2 * n), axis=1)
        ci, pz = ci[inside], points[inside, 2]
        rel = pz - zf[ci[:, 0], ci[:, 1]]
        blocked = np.zeros(self.shape, dtype=bool)
        hit = (rel > band[0]) & (rel < band[1])
        blocked[ci[hit, 0], ci[hit, 1]] = True
        self.clearance = distance_transform_edt(~blocked) * CELL
        step = np.zeros(self.shape)
        for axis in (0, 1):
            d = np.abs(np.diff(zf, axis=axis))
            lo = [slice(None)] * 2
            hi = [slice(None)] * 2
            lo[axis], hi[axis] = slice(None, -1), slice(1, None)
            step[tuple(lo)] = np.maximum(step[tuple(lo)], d)
            step[tuple(hi)] = np.maximum(step[tuple(hi)], d)
        self.walkable = has & (gap <= max_gap) & (step <= max_step)

    def cells(self, xy: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        c = np.floor((xy - self.origin) / CELL).astype(np.int64)
        ok = np.all((c >= 0) & (c < self.shape[0]), axis=1)
        c = np.clip(c, 0, self.shape[0] - 1)
        return c[:, 0], c[:, 1], ok

    def clear(self, xy: np.ndarray, clearance: float) -> bool:
        """Whether every point is on walkable ground at least ``clearance`` from obstacles."""
        i, j, ok = self.cells(xy)
        return bool(
            ok.all() and self.walkable[i, j].all() and (self.clearance[i, j] >= clearance).all()
        )

    def area(self, clearance: float) -> float:
        """Walkable area (m2) at least ``clearance`` from obstacles."""
        return float((self.walkable & (self.clearance >= clearance)).sum() * CELL**2)
