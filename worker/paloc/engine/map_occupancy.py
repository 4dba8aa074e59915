"""Is there map within about a voxel of a point? One gather per point, for millions of points.

The start search pre-scores tens of thousands of hypotheses and gates its refinement by the
same question, mostly for points far from any surface, where an exact KD-tree search is at its
slowest. A dilated voxel occupancy of the prior map answers it instead.
"""

from __future__ import annotations

import numpy as np

from paloc.core.arrays import BoolArray, FloatArray, IntArray


class Occupancy:
    """Voxel occupancy of the map, dilated by one voxel: is there map within ~1 voxel of p?

    Pre-scoring tens of thousands of hypotheses asks this for millions of points, most of them
    far from any surface for wrong hypotheses, where exact KD-tree search is at its slowest.
    A dense boolean grid over the map's bounding box answers with one gather per point (padded
    by two empty cells so clipped out-of-box points miss); maps too large for ``max_cells``
    fall back to sorted int64 keys and one searchsorted.
    """

    OFFSET = 1 << 20

    def __init__(self, points: FloatArray, voxel: float, max_cells: int = 64_000_000):
        self.voxel = voxel
        ijk = np.floor(points / voxel).astype(np.int64)
        self.lo = ijk.min(axis=0) - 2
        self.shape = ijk.max(axis=0) - self.lo + 3
        self.grid: BoolArray | None = None
        self.keys: IntArray | None = None
        if int(np.prod(self.shape)) <= max_cells:
            g = np.zeros(tuple(self.shape), dtype=bool)
            g[tuple((ijk - self.lo).T)] = True
            for axis in range(3):  # 3x3x3 dilation, separable
                d = g.copy()
                lo = [slice(None)] * 3
                hi = [slice(None)] * 3
                lo[axis], hi[axis] = slice(1, None), slice(None, -1)
                d[tuple(lo)] |= g[tuple(hi)]
                d[tuple(hi)] |= g[tuple(lo)]
                g = d
            self.grid = g.ravel()
            self.strides = np.array([self.shape[1] * self.shape[2], self.shape[2], 1])
        else:
            codes = np.unique(self._code(ijk))
            ijk = (
                np.column_stack(
                    [(codes >> 42) & 0x1FFFFF, (codes >> 21) & 0x1FFFFF, codes & 0x1FFFFF]
                )
                - self.OFFSET
            )
            d = np.stack(np.meshgrid(*[np.arange(-1, 2)] * 3, indexing="ij"), -1).reshape(-1, 3)
            self.keys = np.unique(self._code((ijk[:, None, :] + d[None]).reshape(-1, 3)))

    def _code(self, ijk: IntArray) -> IntArray:
        ijk = ijk + self.OFFSET
        code: IntArray = (ijk[:, 0] << 42) | (ijk[:, 1] << 21) | ijk[:, 2]
        return code

    def hits(self, points: FloatArray) -> BoolArray:
        ijk = np.floor(points / self.voxel).astype(np.int64)
        if self.grid is not None:
            ijk = np.clip(ijk - self.lo, 0, self.shape - 1)
            inside: BoolArray = self.grid[ijk @ self.strides]
            return inside
        code = self._code(ijk)
        assert self.keys is not None  # the sparse form, without a grid
        idx = np.minimum(np.searchsorted(self.keys, code), len(self.keys) - 1)
        found: BoolArray = self.keys[idx] == code
        return found
