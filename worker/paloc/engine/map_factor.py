"""Degeneracy-aware map factor (DM): scan-to-prior-map point-to-plane ICP -> partial prior.

The map is downsampled, given normals and a KD-tree ONCE (``PriorMap``); every frame then
costs a few Gauss-Newton iterations, each one batched small_gicp KD-tree query plus vectorised
numpy. Residuals carry a Cauchy kernel (robust to moved furniture and people), and the Hessian
is built from the final correspondences, in gtsam's order [rot, trans], right perturbation.
Noise = (H / sigma_r^2)^-1 with sigma_r^2 the weighted residual variance, floored by a
model-error sigma, restricted to the
well-conditioned subspace by ``degeneracy.restrict_information``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import small_gicp

from paloc.core.geometry import se3_exp, se3_log
from paloc.engine.config import MapFactorConfig
from paloc.engine.degeneracy import (
    DegeneracyResult,
    analyse,
    point_to_plane_jacobians,
    restrict_information,
    weak_information,
)

PARALLEL_QUERY = 50_000  # nearest-neighbour queries below this many run on one thread


def plane_spread(points: np.ndarray, neighbors: np.ndarray, chunk: int = 200_000) -> np.ndarray:
    """(N, 2): the thickness and the narrower width of each point's neighbourhood (indices
    (N, k)): the square roots of the smallest and middle eigenvalues of its covariance."""
    out = np.empty((len(neighbors), 2))
    for s in range(0, len(neighbors), chunk):
        nb = points[neighbors[s : s + chunk]]
        d = nb - nb.mean(axis=1, keepdims=True)
        lam = np.linalg.eigvalsh(np.einsum("nki,nkj->nij", d, d) / nb.shape[1])
        out[s : s + chunk] = np.sqrt(np.maximum(lam[:, :2], 0.0))
    return out


def map_noise(spread: np.ndarray, max_ratio: float, floor: float) -> float:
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
        self, points4: np.ndarray, normals4: np.ndarray, tree: small_gicp.KdTree, threads: int
    ) -> None:
        self._points4, self._normals4 = points4, normals4
        self.points, self.normals = points4[:, :3], normals4[:, :3]
        self.tree, self.threads = tree, threads
        self.caches: dict = {}  # structures derived from the map once (initialisation)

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

    def arrays(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, float]:
        """(points (M, 4), normals (M, 4), has_normal (M,), spread (M, 2), noise) in
        small_gicp's layout: what ``from_arrays`` takes."""
        return self._points4, self._normals4, self.has_normal, self.spread, self.noise

    def __len__(self) -> int:
        return int(self.points.shape[0])

    def nearest(self, query: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Index (-1: none) and squared distance of the nearest map point of each query.

        A frame's few thousand queries run on one thread: OpenMP's second thread saves half
        a millisecond on an idle machine and costs several where other jobs hold the cores
        (3000 queries: 1.1 ms on one thread, 2.3-8 ms on two beside one busy core).

        ``batch_knn_search`` with k = 1 returns numpy arrays; ``batch_nearest_neighbor_search``
        returns Python lists whose conversion cost ~1.3 ms per 3000 points, per iteration.
        """
        threads = self.threads if len(query) >= PARALLEL_QUERY else 1
        idx, sq = self.tree.batch_knn_search(
            np.ascontiguousarray(query, dtype=np.float64), 1, num_threads=threads
        )
        return idx[:, 0].astype(np.int64), sq[:, 0]

    def fit(self, world: np.ndarray, gate: float) -> float:
        """The fitness of points placed in the map: the share within ``gate`` of their
        nearest map point. One measure for the start search, the tracking's trust test and
        the certification, so that a fitness means the same number everywhere: normals play
        no part (a scan point on a bush fits the map as well as one on a wall)."""
        if len(world) == 0:
            return 0.0
        return near_share(self.nearest(world)[1], gate)


def near_share(squared_distances: np.ndarray, gate: float) -> float:
    """Share of squared nearest-map distances within ``gate`` (the fitness)."""
    return float(np.mean(squared_distances < gate**2)) if len(squared_distances) else 0.0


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

    points: np.ndarray  # (M, 3)
    counts: np.ndarray  # (M,)
    covs: np.ndarray  # (M, 3, 3)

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

    def take(self, index: np.ndarray) -> ScanCells:
        return ScanCells(self.points[index], self.counts[index], self.covs[index])

    def weights(
        self, index: np.ndarray, normals_body: np.ndarray, spread_max: float = 0.05
    ) -> np.ndarray:
        """Weights of cells ``index`` matched to these normals, mean 1."""
        spread = np.einsum("ni,nij,nj->n", normals_body, self.covs[index], normals_body)
        w = self.counts[index] * np.minimum(1.0, spread_max**2 / np.maximum(spread, 1e-12))
        return w / max(float(w.mean()), 1e-12) if len(w) else w


@dataclass
class _Associations:
    """Scan cells (body) paired with their map point and world-frame map normal."""

    index: np.ndarray  # into the registered cells
    points: np.ndarray
    normals: np.ndarray
    targets: np.ndarray
    spread: np.ndarray  # (n, 2) the map points' thickness and width
    squared_distances: np.ndarray  # (all cells,) to the nearest map point: the fitness


@dataclass
class MapMatch:
    mode: str  # "full" | "partial" | "skipped"
    T: np.ndarray  # 4x4 measured pose (degenerate components reset to the prediction)
    information: np.ndarray | None  # 6x6 in gtsam [rot, trans]
    inliers: int
    fitness: float  # share of the scan cells within ``fit_gate`` of the map (PriorMap.fit)
    residual: float  # weighted rms point-to-plane residual, m
    degeneracy: DegeneracyResult | None
    reason: str = ""
    free_directions: np.ndarray | None = None  # (6, d) tangent directions flagged degenerate
    points: np.ndarray | None = None  # (M, 3) the registered scan cells (body frame)
    residuals: np.ndarray | None = None  # (M,) their point-to-plane residuals (NaN: no match)


class MapMatcher:
    """Registers deskewed body-frame scans against a ``PriorMap`` and builds the factor data."""

    def __init__(self, prior: PriorMap, cfg: MapFactorConfig, threads: int = 2):
        self.map = prior
        self.cfg = cfg
        self.threads = threads

    def associate(self, src: np.ndarray, T: np.ndarray, max_dist: float) -> _Associations:
        """Nearest map point with a valid normal within ``max_dist`` for each scan point."""
        world = src @ T[:3, :3].T + T[:3, 3]
        idx, sq = self.map.nearest(world)
        ok = (idx >= 0) & (sq < max_dist**2)
        keep = np.flatnonzero(ok)
        keep = keep[self.map.has_normal[idx[keep]]]
        m = idx[keep]
        return _Associations(
            keep, src[keep], self.map.normals[m], self.map.points[m], self.map.spread[m], sq
        )

    def plane_weights(self, a: _Associations, T: np.ndarray, r: np.ndarray) -> np.ndarray:
        """Each residual's weight by how well its map plane is known: the scan's own sigma
        (``point_sigma``) against that plus the plane's thickness and its tilt carried over
        the in-plane distance to the map point (a point-to-distribution residual along the
        normal). The tilt of a normal fitted to k points of width w and thickness s is about
        s / (w sqrt(k)); on a road scanned in rings half a metre apart a scan point matches
        a ring point 0.3 m away, where a 3 degree tilt is 1.5 cm of height. On a TLS map of
        a hall every weight is within 1 % of 1."""
        world = a.points @ T[:3, :3].T + T[:3, 3]
        lateral_sq = np.maximum(np.sum((world - a.targets) ** 2, axis=1) - r**2, 0.0)
        thick, wide = a.spread[:, 0], np.maximum(a.spread[:, 1], 1e-9)
        tilt_sq = (thick / wide) ** 2 / self.cfg.normal_neighbors
        sigma0_sq = self.cfg.point_sigma**2
        return sigma0_sq / (sigma0_sq + thick**2 + lateral_sq * tilt_sq)

    @staticmethod
    def residuals(a: _Associations, T: np.ndarray):
        """Body-frame normals and signed point-to-plane residuals of ``a`` at pose T."""
        R, t = T[:3, :3], T[:3, 3]
        r = np.einsum("ij,ij->i", a.normals, a.points @ R.T + t - a.targets)
        return a.normals @ R, r

    def correspondences(self, src: np.ndarray, T: np.ndarray, max_dist: float):
        """Inlier body points, body-frame normals and signed point-to-plane residuals."""
        a = self.associate(src, T, max_dist)
        n_b, r = self.residuals(a, T)
        return a.points, n_b, r

    def register(self, src: np.ndarray | ScanCells, T: np.ndarray):
        """Point-to-plane Gauss-Newton with Cauchy IRLS weights, from T.

        ``src``: body points (equal weights) or ``ScanCells`` (weighted by count and spread).
        Returns the pose, the final associations (``index`` into ``src``), the inliers'
        body-frame normals and residuals.

        small_gicp's PLANE_ICP weights the residual vector element-wise by the normal, which
        is not the point-to-plane distance for tilted normals and biased the height by ~4 cm
        on sparse 16-beam scans, so the iterations are ours; only the nearest-neighbour search
        (one batched KD-tree query per iteration) is small_gicp's. The step that meets the
        convergence test is below a millimetre, so the correspondences it was computed from
        are kept (residuals and normals re-evaluated exactly at the final pose) instead of
        paying one more KD-tree query for the same associations.

        Two gates: ``max_correspondence`` (1 m) reaches a prediction half a metre off, then
        ``fine_correspondence`` (0.3 m) leaves out the scan points far from any map point:
        points in the map's holes (the blind disc under a mobile scanner, the gaps between
        its scan rings) matched to a rim or a ring up to a metre away, whose plane does not
        run on under them. From the exact pose of a quadruped's 16-beam sensor 0.55 m above
        a real street they pulled the registration down by 14 mm (2 mm with the fine gate).

        A weak anchor (``anchor``) ties the pose to where it started: along a corridor the
        iterations otherwise slid metres along the free axis, and since that axis is only
        nearly the body's x axis, a 2.8 m slide left 7 cm in y and z once x was projected out.
        """
        cfg = self.cfg
        cells = src if isinstance(src, ScanCells) else ScanCells.single(src)
        gates = [cfg.max_correspondence]
        if cfg.fine_correspondence is not None and cfg.fine_correspondence < gates[0]:
            gates.append(cfg.fine_correspondence)
        T_start, result = T, None
        for gate in gates:
            T_gate, a = self._gauss_newton(cells, T, T_start, gate)
            if len(a.index) < 6:
                break  # the finer gate holds too few: keep the coarser result
            T, result = T_gate, a
        if result is None:
            result = self.associate(cells.points, T, gates[0])
        n_b, r = self.residuals(result, T)
        return T, result, n_b, r

    def _gauss_newton(
        self, cells: ScanCells, T: np.ndarray, T_start: np.ndarray, gate: float
    ) -> tuple[np.ndarray, _Associations]:
        """Iterations at one correspondence gate from T; the pose and the associations
        at it (those of the last step, which moved it by less than a millimetre)."""
        cfg = self.cfg
        metric = np.array([cfg.char_length**2] * 3 + [1.0] * 3)  # rotation in metres
        for _ in range(cfg.max_iterations):
            a = self.associate(cells.points, T, gate)
            n_b, r = self.residuals(a, T)
            if len(r) < 6:
                return T, a
            w = (
                cells.weights(a.index, n_b, cfg.spread_max)
                * self.plane_weights(a, T, r)
                / (1.0 + (r / cfg.point_kernel) ** 2)
            )
            J = point_to_plane_jacobians(a.points, n_b)
            Jw = J * w[:, None]
            H = Jw.T @ J
            mu = cfg.anchor * np.linalg.eigvalsh(H / np.sqrt(np.outer(metric, metric))).max()
            offset = se3_log(np.linalg.inv(T_start) @ T)
            try:
                dx = -np.linalg.solve(H + mu * np.diag(metric), Jw.T @ r + mu * metric * offset)
            except np.linalg.LinAlgError:
                return T, a
            T = T @ se3_exp(dx)
            if np.linalg.norm(dx[:3]) < cfg.converged_rot and np.linalg.norm(dx[3:]) < (
                cfg.converged_trans
            ):
                return T, a
        return T, self.associate(cells.points, T, gate)  # not converged: at the final pose

    def match(self, scan_body: np.ndarray, T_pred: np.ndarray) -> MapMatch:
        cfg = self.cfg
        cells = ScanCells.of(scan_body, cfg.scan_voxel)
        if len(cells) > cfg.max_points:  # evenly thinned; H and its noise scale with the count
            cells = cells.take(np.linspace(0, len(cells) - 1, cfg.max_points).astype(np.int64))
        n_src = len(cells)
        if n_src < cfg.min_inliers:
            return self._skip(
                T_pred, 0, 0.0, f"{n_src} scan points after downsampling", cells.points
            )
        T, a, n_b, r = self.register(cells, T_pred)
        p = a.points
        residuals = np.full(n_src, np.nan)  # per cell at the registered pose (NaN: no match)
        residuals[a.index] = r
        inliers = len(r)
        fitness = near_share(a.squared_distances, cfg.fit_gate)
        if inliers < cfg.min_inliers or fitness < cfg.min_fitness:
            return self._skip(T_pred, inliers, fitness, "too few map correspondences", cells.points)
        # The noise model counts every voxel as one observation (Cauchy and plane weights
        # only): the counts fix where the registration lands, but weighting H by them
        # tightened the factors by the densest voxels' residuals and cost 2-4 cm of corridor
        # ATE. The plane weights whiten each residual by its own expected sigma.
        w = self.plane_weights(a, T, r) / (1.0 + (r / cfg.point_kernel) ** 2)
        J = point_to_plane_jacobians(p, n_b)
        H = (J * w[:, None]).T @ J
        dof = max(float(w.sum()) - 6.0, 1.0)
        var = float(np.sum(w * r**2) / dof)
        residual = float(np.sqrt(var))
        info = H / max(var, 1e-8)
        deg = analyse(
            H,
            n_b,
            inliers,
            char_length=cfg.char_length,
            de_thres=cfg.de_thres,
            eig_thres=cfg.eig_thres,
            s_thres=cfg.s_thres,
        )
        info = full = self._floor(info)
        if cfg.degeneracy:
            info = restrict_information(info, deg, cfg.char_length)
            mode = "partial" if deg.degenerate else "full"
        else:
            deg.kept_rank = 6
            mode = "full"
        if deg.kept_rank == 0:
            return self._skip(
                T_pred, inliers, fitness, "no well-conditioned direction", cells.points
            )
        T_meas = T
        free = None
        if mode == "partial":
            w_i, U = np.linalg.eigh(info)
            strong_mask = w_i > 1e-6 * w_i.max()
            strong, free = U[:, strong_mask], U[:, ~strong_mask]
            weak, kept = weak_information(
                full, free, cfg.weak_sigma, cfg.char_length, cfg.weak_inflation
            )
            if kept.size:
                info = info + weak
                T = T @ se3_exp(self._unanchored(kept, J, w, r))
                strong = np.linalg.qr(np.hstack([strong, kept]))[0]
            # keep the ICP correction only where the factor constrains the pose
            xi = se3_log(np.linalg.inv(T_pred) @ T)
            T_meas = T_pred @ se3_exp(strong @ (strong.T @ xi))
        return MapMatch(
            mode,
            T_meas,
            info,
            inliers,
            fitness,
            residual,
            deg,
            free_directions=free,
            points=cells.points,
            residuals=residuals,
        )

    @staticmethod
    def _unanchored(dirs: np.ndarray, J: np.ndarray, w: np.ndarray, r: np.ndarray) -> np.ndarray:
        """Gauss-Newton step along ``dirs`` (6, d) without the registration's anchor.

        Along a weakly measured direction the anchor holds the registration near the
        prediction, so the pose it returns there is mostly the prediction; the weak factor
        must carry what the points say instead.
        """
        JF = J @ dirs
        A = (JF * w[:, None]).T @ JF
        try:
            step = -np.linalg.solve(A, (JF * w[:, None]).T @ r)
        except np.linalg.LinAlgError:
            return np.zeros(6)
        return dirs @ step

    def _floor(self, info: np.ndarray) -> np.ndarray:
        """Cap the information with a model-error floor: (Cov + F)^-1, F = diag(floor^2).

        Written as info (I + F info)^-1, which needs no inverse of a (near-)singular info.
        Adding the floor per eigen-direction of info instead mixed radians and metres: a
        direction half roll and half sideways translation got the 5 mm translation floor, and
        the roll of a corridor factor was left at 3-4 mrad (marginal) instead of 0.6.
        """
        F = np.diag([self.cfg.sigma_floor_rot**2] * 3 + [self.cfg.sigma_floor_trans**2] * 3)
        info = 0.5 * (info + info.T)
        capped = info @ np.linalg.inv(np.eye(6) + F @ info)
        return 0.5 * (capped + capped.T)

    @staticmethod
    def _skip(
        T_pred: np.ndarray, inliers: int, fitness: float, reason: str, points=None
    ) -> MapMatch:
        return MapMatch(
            "skipped", T_pred, None, inliers, fitness, float("nan"), None, reason, points=points
        )
