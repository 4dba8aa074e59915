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

from paloc.engine.config import MapFactorConfig
from paloc.engine.degeneracy import (
    DegeneracyResult,
    analyse,
    point_to_plane_jacobians,
    restrict_information,
)


class PriorMap:
    """Downsampled prior map with normals and a KD-tree, built once for the whole run."""

    def __init__(self, points: np.ndarray, voxel: float, neighbors: int = 10, threads: int = 2):
        pts = np.ascontiguousarray(points, dtype=np.float64)
        self.cloud, self.tree = small_gicp.preprocess_points(
            pts, downsampling_resolution=voxel, num_neighbors=neighbors, num_threads=threads
        )
        self.points = np.asarray(self.cloud.points())[:, :3]
        self.normals = np.asarray(self.cloud.normals())[:, :3]
        self.threads = threads

    def __len__(self) -> int:
        return int(self.points.shape[0])

    def nearest(self, query: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        idx, sq = self.tree.batch_nearest_neighbor_search(
            np.ascontiguousarray(query, dtype=np.float64), num_threads=self.threads
        )
        return np.asarray(idx, dtype=np.int64), np.asarray(sq)


@dataclass
class MapMatch:
    mode: str  # "full" | "partial" | "skipped"
    T: np.ndarray  # 4x4 measured pose (degenerate components reset to the prediction)
    information: np.ndarray | None  # 6x6 in gtsam [rot, trans]
    inliers: int
    fitness: float
    residual: float  # weighted rms point-to-plane residual, m
    degeneracy: DegeneracyResult | None
    reason: str = ""
    free_directions: np.ndarray | None = None  # (6, d) tangent directions the map leaves free


def _se3_log(T: np.ndarray) -> np.ndarray:
    import gtsam

    return gtsam.Pose3.Logmap(gtsam.Pose3(T))


def _se3_exp(xi: np.ndarray) -> np.ndarray:
    import gtsam

    return gtsam.Pose3.Expmap(xi).matrix()


class MapMatcher:
    """Registers deskewed body-frame scans against a ``PriorMap`` and builds the factor data."""

    def __init__(self, prior: PriorMap, cfg: MapFactorConfig, threads: int = 2):
        self.map = prior
        self.cfg = cfg
        self.threads = threads

    def correspondences(self, src: np.ndarray, T: np.ndarray, max_dist: float):
        """Inlier body points, body-frame normals and signed point-to-plane residuals."""
        R, t = T[:3, :3], T[:3, 3]
        world = src @ R.T + t
        idx, sq = self.map.nearest(world)
        ok = (idx >= 0) & (sq < max_dist**2)
        n_w = self.map.normals[idx[ok]]
        good = np.linalg.norm(n_w, axis=1) > 0.5  # small_gicp leaves zero normals when unsure
        ok_idx = np.flatnonzero(ok)[good]
        n_w = n_w[good]
        r = np.einsum("ij,ij->i", n_w, world[ok_idx] - self.map.points[idx[ok_idx]])
        return src[ok_idx], n_w @ R, r

    def register(self, src: np.ndarray, T: np.ndarray):
        """Point-to-plane Gauss-Newton with Cauchy IRLS weights, from T.

        small_gicp's PLANE_ICP weights the residual vector element-wise by the normal, which
        is not the point-to-plane distance for tilted normals and biased the height by ~4 cm
        on sparse 16-beam scans, so the iterations are ours; only the nearest-neighbour search
        (one batched KD-tree query per iteration) is small_gicp's.
        """
        cfg = self.cfg
        for _ in range(cfg.max_iterations):
            p, n_b, r = self.correspondences(src, T, cfg.max_correspondence)
            if len(r) < 6:
                break
            w = 1.0 / (1.0 + (r / cfg.point_kernel) ** 2)
            J = point_to_plane_jacobians(p, n_b)
            H = (J * w[:, None]).T @ J
            g = (J * w[:, None]).T @ r
            try:
                dx = -np.linalg.solve(H + 1e-9 * np.trace(H) * np.eye(6), g)
            except np.linalg.LinAlgError:
                break
            T = T @ _se3_exp(dx)
            if np.linalg.norm(dx[:3]) < 1e-4 and np.linalg.norm(dx[3:]) < 5e-4:
                break
        p, n_b, r = self.correspondences(src, T, cfg.max_correspondence)
        return T, p, n_b, r

    def match(self, scan_body: np.ndarray, T_pred: np.ndarray) -> MapMatch:
        cfg = self.cfg
        src = np.asarray(
            small_gicp.voxelgrid_sampling(
                np.ascontiguousarray(scan_body, dtype=np.float64), cfg.scan_voxel
            ).points()
        )[:, :3]
        if len(src) > cfg.max_points:  # evenly thinned; H and its noise scale with the count
            src = src[np.linspace(0, len(src) - 1, cfg.max_points).astype(np.int64)]
        n_src = len(src)
        if n_src < cfg.min_inliers:
            return self._skip(T_pred, 0, 0.0, f"{n_src} scan points after downsampling")
        T, p, n_b, r = self.register(src, T_pred)
        inliers = len(r)
        fitness = inliers / n_src
        if inliers < cfg.min_inliers or fitness < cfg.min_fitness:
            return self._skip(T_pred, inliers, fitness, "too few map correspondences")
        w = 1.0 / (1.0 + (r / cfg.point_kernel) ** 2)  # Cauchy IRLS weights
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
        info = self._floor(info)
        if cfg.degeneracy:
            info = restrict_information(info, deg, cfg.char_length)
            mode = "partial" if deg.degenerate else "full"
        else:
            deg.kept_rank = 6
            mode = "full"
        if deg.kept_rank == 0:
            return self._skip(T_pred, inliers, fitness, "no well-conditioned direction")
        T_meas = T
        free = None
        if mode == "partial":
            # keep the ICP correction only where the map constrains the pose
            xi = _se3_log(np.linalg.inv(T_pred) @ T)
            w_i, U = np.linalg.eigh(info)
            strong_mask = w_i > 1e-6 * w_i.max()
            strong = U[:, strong_mask]
            free = U[:, ~strong_mask]
            T_meas = T_pred @ _se3_exp(strong @ (strong.T @ xi))
        return MapMatch(mode, T_meas, info, inliers, fitness, residual, deg, free_directions=free)

    def _floor(self, info: np.ndarray) -> np.ndarray:
        """Cap the information with a model-error floor: Cov + diag(floor^2)."""
        floor = np.array([self.cfg.sigma_floor_rot] * 3 + [self.cfg.sigma_floor_trans] * 3) ** 2
        w, U = np.linalg.eigh(0.5 * (info + info.T))
        w = np.maximum(w, 1e-12)
        per_dir = (U**2).T @ floor  # floor variance along each eigen-direction
        w = 1.0 / (1.0 / w + per_dir)
        return (U * w) @ U.T

    @staticmethod
    def _skip(T_pred: np.ndarray, inliers: int, fitness: float, reason: str) -> MapMatch:
        return MapMatch("skipped", T_pred, None, inliers, fitness, float("nan"), None, reason)
