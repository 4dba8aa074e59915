"""The prior map as the registration uses it: downsampled once, with normals, how well
each point's neighbourhood defines its plane, the map's own noise, and a KD-tree.

Built once per map (``map_cache`` stores its arrays); every frame's registration
(``map_factor``), the start search and the certification query it.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import small_gicp

from paloc.core.arrays import BoolArray, FloatArray, IntArray
from paloc.engine.map_occupancy import Occupancy

PARALLEL_QUERY = 50_000  # nearest-neighbour queries below this many run on one thread


def plane_spread(points: FloatArray, neighbors: IntArray, chunk: int = 200_000) -> FloatArray:
    """(N, 2): the thickness and the narrower width of each point's neighbourhood (indices
    (N, k)): the square roots of the smallest and middle eigenvalues of its covariance."""
    out = np.empty((len(neighbors), 2))
    for s in range(0, len(neighbors), chunk):
        nb = points[neighbors[s : s + chunk]]
        d = nb - nb.mean(axis=1, keepdims=True)
        lam = np.linalg.eigvalsh(np.einsum("nki,nkj->nij", d, d) / nb.shape[1])
        out[s : s + chunk] = np.sqrt(np.maximum(lam[:, :2], 0.0))
    return out


def map_noise(spread: FloatArray, max_ratio: float, floor: float) -> float:
    """The map's own noise: the median thickness of its plane-like neighbourhoods (thinner
    than ``max_ratio`` of their width), at least ``floor``. A TLS map of a hall is 1-2 mm
    thick there, the accumulated sweeps of a mobile scanner 1-2 cm."""
    plane_like = spread[:, 0] <= max_ratio * spread[:, 1]
    if not plane_like.any():
        return floor
    return max(float(np.median(spread[plane_like, 0])), floor)


class PriorMap:
    """Downsampled prior map with normals and a KD-tree, built once for the whole run.

    A point carries a normal where its neighbourhood defines one: a plane (thinner than
    ``max_thickness_ratio`` of its width; a line of one scan ring, a corner or a bush is
    not) no thicker than ``noise_multiple`` times the map's own noise (``map_noise``). At a
    floor-wall corner the fitted normal is tilted by up to 45 degrees, a biased plane for
    every scan point near it; a fixed thickness cut (the surface variation below 0.005 that
    suits a TLS map of boxes) left a real street's map, 1-2 cm thick, with a normal on 31 %
    of its voxels; relative to its own noise, 71 %, and a box world's the same as before.
    ``spread`` (thickness, width) stays per point: a match weighs its residual by how well
    the plane is known (``MapMatcher.plane_weights``).
    """

    def __init__(
        self,
        points: np.ndarray,
        voxel: float,
        neighbors: int = 10,
        threads: int = 2,
        max_thickness_ratio: float = 0.35,
        noise_multiple: float = 4.0,
    ):
        pts = np.ascontiguousarray(points, dtype=np.float64)
        # downsampled and tree-built on one thread: small_gicp's parallel voxel grid returns
        # the points in a run-dependent order, and every later sum over them then differs in
        # the last digits (the same inputs must give the same trajectory); it is not slower
        cloud = small_gicp.voxelgrid_sampling(pts, voxel, num_threads=1)
        tree = small_gicp.KdTree(cloud, num_threads=1)
        small_gicp.estimate_normals(cloud, tree, num_neighbors=neighbors, num_threads=threads)
        self._adopt(np.asarray(cloud.points()), np.asarray(cloud.normals()), tree, threads)
        nb, _ = self.tree.batch_knn_search(self.points, neighbors, num_threads=threads)
        self.spread = plane_spread(self.points, nb)
        self.noise = map_noise(self.spread, max_thickness_ratio, 0.01 * voxel)
        planar = (self.spread[:, 0] <= max_thickness_ratio * self.spread[:, 1]) & (
            self.spread[:, 0] <= noise_multiple * self.noise
        )
        # small_gicp leaves zero normals where it is unsure; checked once, not per query
        unit = np.einsum("ij,ij->i", self.normals, self.normals) > 0.25
        self.has_normal = unit & planar

    def _adopt(
        self, points4: FloatArray, normals4: FloatArray, tree: small_gicp.KdTree, threads: int
    ) -> None:
        self._points4, self._normals4 = points4, normals4
        self.points, self.normals = points4[:, :3], normals4[:, :3]
        self.tree, self.threads = tree, threads
        # structures derived from the map once (initialisation), by kind
        self.caches: dict[str, dict[Any, Any]] = {}

    @classmethod
    def from_arrays(
        cls,
        points4: np.ndarray,
        normals4: np.ndarray,
        has_normal: np.ndarray,
        spread: np.ndarray,
        noise: float,
        threads: int = 2,
    ) -> PriorMap:
        """The map as ``arrays`` gave it (stored by ``map_cache``): only the KD-tree is built
        again, over the same points in the same order, so every query answers the same."""
        self = cls.__new__(cls)
        points4 = np.ascontiguousarray(points4, dtype=np.float64)
        tree = small_gicp.KdTree(small_gicp.PointCloud(points4), num_threads=1)
        self._adopt(points4, np.ascontiguousarray(normals4, dtype=np.float64), tree, threads)
        self.has_normal = np.asarray(has_normal, dtype=bool)
        self.spread = np.asarray(spread, dtype=np.float64)
        self.noise = float(noise)
        return self

    def arrays(self) -> tuple[FloatArray, FloatArray, BoolArray, FloatArray, float]:
        """(points (M, 4), normals (M, 4), has_normal (M,), spread (M, 2), noise) in
        small_gicp's layout: what ``from_arrays`` takes."""
        return self._points4, self._normals4, self.has_normal, self.spread, self.noise

    def __len__(self) -> int:
        return int(self.points.shape[0])

    def nearest(
        self, query: FloatArray, within: float | None = None
    ) -> tuple[IntArray, FloatArray]:
        """Index (-1: none) and squared distance of the nearest map point of each query;
        with ``within`` (m), a query with no map point that near gets -1 and infinity.

        A KD-tree search is at its slowest far from every point: 3000 queries near the map
        take 1.3 ms, inside its bounding box 12 ms, 30 m above it 190 ms (a scan registered
        at a wrong place, or the sky and the far streets of a scan larger than the map:
        a third of a second per frame). A voxel occupancy of the map dilated by ``within``
        (``map_occupancy``) answers "no map that near" with one gather, and only the rest
        are searched: the same answer within ``within``.

        A frame's few thousand queries run on one thread: OpenMP's second thread saves half
        a millisecond on an idle machine and costs several where other jobs hold the cores
        (3000 queries: 1.1 ms on one thread, 2.3-8 ms on two beside one busy core).

        ``batch_knn_search`` with k = 1 returns numpy arrays; ``batch_nearest_neighbor_search``
        returns Python lists whose conversion cost ~1.3 ms per 3000 points, per iteration.
        """
        query = np.ascontiguousarray(query, dtype=np.float64)
        if within is None:
            return self._search(query)
        near = np.flatnonzero(self._occupancy(within).hits(query))
        idx, sq = np.full(len(query), -1, np.int64), np.full(len(query), np.inf)
        idx[near], sq[near] = self._search(np.ascontiguousarray(query[near]))
        return idx, sq

    def _search(self, query: FloatArray) -> tuple[IntArray, FloatArray]:
        threads = self.threads if len(query) >= PARALLEL_QUERY else 1
        idx, sq = self.tree.batch_knn_search(query, 1, num_threads=threads)
        return idx[:, 0].astype(np.int64), sq[:, 0]

    def _occupancy(self, within: float) -> Occupancy:
        """The map's occupancy at voxels of ``within`` (built once per distance): a point
        with map within ``within`` always hits it (the grid is dilated by a voxel)."""
        grids: dict[float, Occupancy] = self.caches.setdefault("near", {})
        if within not in grids:
            grids[within] = Occupancy(self.points, within)
        return grids[within]

    def fit(self, world: FloatArray, gate: float) -> float:
        """The fitness of points placed in the map: the share within ``gate`` of their
        nearest map point. One measure for the start search, the tracking's trust test and
        the certification, so that a fitness means the same number everywhere: normals play
        no part (a scan point on a bush fits the map as well as one on a wall)."""
        if len(world) == 0:
            return 0.0
        return near_share(self.nearest(world, gate)[1], gate)


def near_share(squared_distances: FloatArray, gate: float) -> float:
    """Share of squared nearest-map distances within ``gate`` (the fitness)."""
    return float(np.mean(squared_distances < gate**2)) if len(squared_distances) else 0.0
