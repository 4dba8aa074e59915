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

from paloc.core.arrays import FloatArray, IntArray
from paloc.core.geometry import se3_exp, se3_log
from paloc.engine.config import MapFactorConfig
from paloc.engine.degeneracy import (
    DegeneracyResult,
    analyse,
    point_to_plane_jacobians,
    restrict_information,
    weak_information,
)
from paloc.engine.prior_map import PriorMap, near_share
from paloc.engine.scan_cells import ScanCells


@dataclass
class _Associations:
    """Scan cells (body) paired with their map point and world-frame map normal."""

    index: IntArray  # into the registered cells
    points: FloatArray
    normals: FloatArray
    targets: FloatArray
    spread: FloatArray  # (n, 2) the map points' thickness and width
    squared_distances: FloatArray  # (all cells,) to the nearest map point: the fitness


@dataclass
class MapMatch:
    mode: str  # "full" | "partial" | "skipped"
    T: FloatArray  # 4x4 measured pose (degenerate components reset to the prediction)
    information: FloatArray | None  # 6x6 in gtsam [rot, trans]
    inliers: int
    fitness: float  # share of the scan cells within ``fit_gate`` of the map (PriorMap.fit)
    residual: float  # weighted rms point-to-plane residual, m
    degeneracy: DegeneracyResult | None
    reason: str = ""
    free_directions: FloatArray | None = None  # (6, d) tangent directions flagged degenerate
    points: FloatArray | None = None  # (M, 3) the registered scan cells (body frame)
    residuals: FloatArray | None = None  # (M,) their point-to-plane residuals (NaN: no match)


class MapMatcher:
    """Registers deskewed body-frame scans against a ``PriorMap`` and builds the factor data."""

    def __init__(self, prior: PriorMap, cfg: MapFactorConfig, threads: int = 2):
        self.map = prior
        self.cfg = cfg
        self.threads = threads

    def associate(self, src: FloatArray, T: FloatArray, max_dist: float) -> _Associations:
        """Nearest map point with a valid normal within ``max_dist`` for each scan point."""
        world = src @ T[:3, :3].T + T[:3, 3]
        idx, sq = self.map.nearest(world, max(max_dist, self.cfg.fit_gate))
        ok = (idx >= 0) & (sq < max_dist**2)
        keep = np.flatnonzero(ok)
        keep = keep[self.map.has_normal[idx[keep]]]
        m = idx[keep]
        return _Associations(
            keep, src[keep], self.map.normals[m], self.map.points[m], self.map.spread[m], sq
        )

    def plane_weights(self, a: _Associations, T: FloatArray, r: FloatArray) -> FloatArray:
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
        weights: FloatArray = sigma0_sq / (sigma0_sq + thick**2 + lateral_sq * tilt_sq)
        return weights

    @staticmethod
    def residuals(a: _Associations, T: FloatArray) -> tuple[FloatArray, FloatArray]:
        """Body-frame normals and signed point-to-plane residuals of ``a`` at pose T."""
        R, t = T[:3, :3], T[:3, 3]
        r = np.einsum("ij,ij->i", a.normals, a.points @ R.T + t - a.targets)
        return a.normals @ R, r

    def correspondences(
        self, src: FloatArray, T: FloatArray, max_dist: float
    ) -> tuple[FloatArray, FloatArray, FloatArray]:
        """Inlier body points, body-frame normals and signed point-to-plane residuals."""
        a = self.associate(src, T, max_dist)
        n_b, r = self.residuals(a, T)
        return a.points, n_b, r

    def register(
        self, src: FloatArray | ScanCells, T: FloatArray
    ) -> tuple[FloatArray, _Associations, FloatArray, FloatArray]:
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
        self, cells: ScanCells, T: FloatArray, T_start: FloatArray, gate: float
    ) -> tuple[FloatArray, _Associations]:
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

    def match(self, scan_body: FloatArray, T_pred: FloatArray) -> MapMatch:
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
    def _unanchored(dirs: FloatArray, J: FloatArray, w: FloatArray, r: FloatArray) -> FloatArray:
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
        along: FloatArray = dirs @ step
        return along

    def _floor(self, info: FloatArray) -> FloatArray:
        """Cap the information with a model-error floor: (Cov + F)^-1, F = diag(floor^2).

        Written as info (I + F info)^-1, which needs no inverse of a (near-)singular info.
        Adding the floor per eigen-direction of info instead mixed radians and metres: a
        direction half roll and half sideways translation got the 5 mm translation floor, and
        the roll of a corridor factor was left at 3-4 mrad (marginal) instead of 0.6.
        """
        F = np.diag([self.cfg.sigma_floor_rot**2] * 3 + [self.cfg.sigma_floor_trans**2] * 3)
        info = 0.5 * (info + info.T)
        capped = info @ np.linalg.inv(np.eye(6) + F @ info)
        symmetric: FloatArray = 0.5 * (capped + capped.T)
        return symmetric

    @staticmethod
    def _skip(
        T_pred: FloatArray,
        inliers: int,
        fitness: float,
        reason: str,
        points: FloatArray | None = None,
    ) -> MapMatch:
        return MapMatch(
            "skipped", T_pred, None, inliers, fitness, float("nan"), None, reason, points=points
        )
