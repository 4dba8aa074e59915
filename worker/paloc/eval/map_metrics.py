"""Map accuracy and completeness of an estimated point cloud against a reference map (MapEval).

With d_i the distance from estimated point i (after the alignment T) to its nearest reference
point, g_k the distance from reference point k to its nearest estimated point, N_est / N_ref
the point counts and N_corr = |{i : d_i ≤ icp_max_distance}|, for each threshold τ:

- AC(τ)  = sqrt(Σ_{d_i ≤ τ} d_i² / N_corr)       (MapEval's "RMSE/AC": denominator N_corr)
- COM(τ) = |{i : d_i ≤ τ}| / N_est                 (MapEval's "Comp", est -> reference)
- coverage(τ) = |{k : g_k ≤ τ}| / N_ref            (reverse: share of the reference covered)
- F(τ) = 2 COM · coverage / (COM + coverage)       (precision = COM, recall = coverage)
- inlier mean / std of {d_i ≤ τ}
- Chamfer = mean_i d_i + mean_k g_k                 (no threshold, MapEval's "full CD")

Nearest neighbours: scipy cKDTree, queried in the other tree's leaf order (spatially
coherent, ~3x faster than random order) and bounded at the largest threshold; the points
beyond it are re-queried unbounded, so every distance (and Chamfer) stays exact.

Georeferenced maps are scored relative to the reference's local origin (``paloc.io.
local_origin``): ICP rotating about a zero 5000 km away is ill-conditioned. The transform
and the aligned estimate are reported in the maps' own frame.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any, Protocol

import numpy as np
from numpy.typing import ArrayLike

from paloc.core.arrays import FloatArray, IntArray
from paloc.errors import PalocError
from paloc.eval.options import MapEvalOptions
from paloc.io.local_origin import local_origin
from paloc.io.map_loader import voxel_downsample

if TYPE_CHECKING:
    from scipy.spatial import cKDTree


@dataclass
class MapEvaluation:
    options: MapEvalOptions
    transform: FloatArray  # 4x4 applied to the estimate (initial, refined by ICP if asked)
    n_est: int
    n_ref: int
    n_corr: int
    d_est: FloatArray  # (N_est,) est -> ref NN distance, in input order
    d_ref: FloatArray  # (N_ref,) ref -> est NN distance
    per_threshold: list[dict[str, Any]]
    chamfer: float
    est_aligned: FloatArray  # estimate after T (for the error-coloured map)
    icp: dict[str, Any] | None = None
    timings_s: dict[str, float] = field(default_factory=dict)

    def to_dict(self) -> dict[str, Any]:
        return {
            "options": self.options.to_dict(),
            "transform": self.transform.tolist(),
            "icp": self.icp,
            "points": {
                "estimate": self.n_est,
                "reference": self.n_ref,
                "correspondences": self.n_corr,
            },
            "fitness": self.n_corr / self.n_est,
            "chamfer_m": self.chamfer,
            "mean_est_to_ref_m": float(self.d_est.mean()),
            "mean_ref_to_est_m": float(self.d_ref.mean()),
            "thresholds": self.per_threshold,
            "timings_s": self.timings_s,
        }


def _check_points(points: ArrayLike, name: str) -> FloatArray:
    p = np.asarray(points, dtype=np.float64)
    if p.ndim != 2 or p.shape[1] < 3:
        raise PalocError(f"{name} map: points have shape {p.shape}, expected (N, 3)")
    p = np.ascontiguousarray(p[:, :3])
    finite = np.isfinite(p).all(axis=1)
    if not finite.all():
        raise PalocError(f"{name} map: {int((~finite).sum())} of {len(p)} points are not finite")
    if len(p) == 0:
        raise PalocError(f"{name} map has no points")
    return p


# A map is a site, not the planet: beyond this from its origin a point is a corrupt value or a
# unit mistake (ECEF coordinates stay below 6.4e6 m) ...
MAX_COORDINATE_M = 1e7
# ... and a voxel grid at most this many cells along an axis (open3d indexes voxels with
# 32-bit integers and refuses wider grids with an exception, not a reason)
MAX_VOXELS_PER_AXIS = 2**30


def check_extent(points: FloatArray, voxel: float | None, name: str) -> None:
    """Refuse, naming the map, a cloud that cannot be voxelised at ``voxel`` m (finite
    points assumed): a point absurdly far off, or an extent too wide for the grid."""
    if len(points) == 0:
        return
    far = float(np.abs(points).max())
    if far > MAX_COORDINATE_M:
        raise PalocError(
            f"{name} map: a point lies {far:.3g} m from the origin (at most "
            f"{MAX_COORDINATE_M:.0e} m; a corrupt point, or millimetres for metres?)"
        )
    if voxel:
        extent = float((points.max(axis=0) - points.min(axis=0)).max())
        if extent / voxel > MAX_VOXELS_PER_AXIS:
            raise PalocError(
                f"{name} map: its extent of {extent:.3g} m is {extent / voxel:.3g} voxels of "
                f"{voxel:g} m along an axis (at most 2^30); use a larger voxel"
            )


def _nn_distances(
    tree: cKDTree, queries: FloatArray, order: IntArray, bound: float, workers: int
) -> FloatArray:
    """Exact NN distance of every query, in input order; ``order`` is a coherent query order.

    First pass bounded at ``bound`` (the largest threshold: cheap, covers most points), then
    the rest unbounded, so every distance is exact (Chamfer needs the far ones too).
    """
    q = queries[order]
    # an array for (N, 3) queries: scipy's types also allow one point's float
    d_sorted = np.asarray(
        tree.query(q, workers=workers, distance_upper_bound=bound)[0], dtype=np.float64
    )
    far = ~np.isfinite(d_sorted)
    if far.any():
        d_sorted[far], _ = tree.query(q[far], workers=workers)
    d = np.empty(len(queries))
    d[order] = d_sorted
    return d


class _Registration(Protocol):
    """What is read of small_gicp's ``RegistrationResult`` (small_gicp ships no types)."""

    T_target_source: FloatArray  # 4x4
    converged: bool
    iterations: int
    num_inliers: int
    error: float


def refine_icp(
    ref: FloatArray, est: FloatArray, init: FloatArray, opts: MapEvalOptions
) -> dict[str, Any]:
    """small_gicp registration of the estimate onto the reference, starting from ``init``.

    The result is kept only if ICP converged and did not lower the share of (downsampled)
    estimated points within the largest threshold; otherwise ``init`` stays and the report
    says why. Degenerate scenes (one plane, a long corridor) otherwise slide silently.
    """
    import small_gicp
    from scipy.spatial import cKDTree

    ref_ds, est_ds = voxel_downsample(ref, opts.icp_voxel), voxel_downsample(est, opts.icp_voxel)
    result: _Registration = small_gicp.align(
        ref_ds,
        est_ds,
        init,
        registration_type=opts.icp_method.value,
        downsampling_resolution=opts.icp_voxel,
        max_correspondence_distance=opts.icp_max_distance,
        voxel_resolution=max(opts.icp_max_distance, opts.icp_voxel),
        num_threads=2,
        max_iterations=50,
    )
    T = np.asarray(result.T_target_source)
    tree = cKDTree(ref_ds)
    tau = max(opts.thresholds)

    def share(M: FloatArray) -> float:
        d, _ = tree.query(est_ds @ M[:3, :3].T + M[:3, 3], distance_upper_bound=tau, workers=-1)
        return float(np.isfinite(d).mean())

    before, after = share(init), share(T)
    accepted = bool(result.converged) and after >= before
    reason = (
        None
        if accepted
        else (
            "ICP did not converge"
            if not result.converged
            else f"ICP lowered the inlier share at {tau:g} m ({before:.4f} -> {after:.4f})"
        )
    )
    return {
        "method": opts.icp_method,
        "converged": bool(result.converged),
        "iterations": int(result.iterations),
        "num_inliers": int(result.num_inliers),
        "error": float(result.error),
        "voxel_m": opts.icp_voxel,
        "accepted": accepted,
        "rejected_because": reason,
        "inlier_share_before": before,
        "inlier_share_after": after,
        "T_icp": T.tolist(),
        "T": T if accepted else init,
    }


def evaluate_maps(
    ref_points: ArrayLike, est_points: ArrayLike, options: MapEvalOptions | None = None
) -> MapEvaluation:
    """All metrics of the module docstring for an estimated map against a reference map."""
    import time
    from concurrent.futures import ThreadPoolExecutor

    from scipy.spatial import cKDTree

    opts = options or MapEvalOptions()
    timings: dict[str, float] = {}
    t0 = time.perf_counter()
    ref = _check_points(ref_points, "reference")
    est = _check_points(est_points, "estimated")
    for points, name in ((ref, "reference"), (est, "estimated")):
        for voxel in (opts.voxel, opts.icp_voxel if opts.icp else None):
            check_extent(points, voxel, name)
    if opts.voxel:
        ref, est = voxel_downsample(ref, opts.voxel), voxel_downsample(est, opts.voxel)
        timings["voxel"] = time.perf_counter() - t0
    T = np.eye(4) if opts.initial_transform is None else opts.initial_transform
    origin = local_origin(ref)
    ref, est, T = ref - origin, est - origin, _about(T, origin)
    icp = None
    if opts.icp:
        t1 = time.perf_counter()
        icp = refine_icp(ref, est, T, opts)
        T = icp.pop("T")
        icp["T_icp"] = _about(np.asarray(icp["T_icp"]), -origin).tolist()
        timings["icp"] = time.perf_counter() - t1
    est = est @ T[:3, :3].T + T[:3, 3]
    t1 = time.perf_counter()
    # the two builds are single-threaded and release the GIL: run them side by side. Leaves
    # of 64 (not 16) cut the cost of far points (outliers, unmapped areas) by a third.
    with ThreadPoolExecutor(2) as pool:
        tree_ref, tree_est = pool.map(
            lambda p: cKDTree(p, leafsize=64, balanced_tree=False, compact_nodes=False), (ref, est)
        )
    timings["kdtree"] = time.perf_counter() - t1
    t1 = time.perf_counter()
    bound = max(opts.thresholds) * (1 + 1e-9)
    d_est = _nn_distances(tree_ref, est, tree_est.indices, bound, opts.workers)
    d_ref = _nn_distances(tree_est, ref, tree_ref.indices, bound, opts.workers)
    timings["nn"] = time.perf_counter() - t1
    n_corr = int((d_est <= opts.icp_max_distance).sum())
    per = [_threshold_metrics(d_est, d_ref, tau, n_corr) for tau in opts.thresholds]
    timings["total"] = time.perf_counter() - t0
    return MapEvaluation(
        opts,
        _about(T, -origin),
        len(est),
        len(ref),
        n_corr,
        d_est,
        d_ref,
        per,
        float(d_est.mean() + d_ref.mean()),
        est + origin,
        icp,
        timings,
    )


def _about(T: FloatArray, origin: FloatArray) -> FloatArray:
    """The transform ``T`` of map coordinates written for coordinates relative to ``origin``
    (p_local = p - origin); ``-origin`` converts back."""
    out = np.array(T, dtype=np.float64)
    out[:3, 3] = T[:3, :3] @ origin + T[:3, 3] - origin
    return out


def _threshold_metrics(
    d_est: FloatArray, d_ref: FloatArray, tau: float, n_corr: int
) -> dict[str, Any]:
    inl = d_est <= tau
    n_in = int(inl.sum())
    com = n_in / d_est.size
    cov = float((d_ref <= tau).sum()) / d_ref.size
    ac = float(np.sqrt(np.sum(d_est[inl] ** 2) / n_corr)) if n_corr else None
    f = 2 * com * cov / (com + cov) if com + cov > 0 else 0.0
    d_in = d_est[inl]
    return {
        "tau_m": tau,
        "ac_m": ac,
        "com": com,
        "coverage": cov,
        "f_score": f,
        "n_inliers": n_in,
        "inlier_mean_m": float(d_in.mean()) if n_in else None,
        "inlier_std_m": float(d_in.std()) if n_in else None,
    }


def write_error_map(path: str, points: ArrayLike, d: FloatArray, clip: float) -> None:
    """The estimated map coloured by its error (jet, 0 -> blue, ≥ ``clip`` -> red), PCD/PLY."""
    from matplotlib import colormaps

    from paloc.io.point_clouds import write_cloud

    colours = colormaps["jet"](np.clip(d / clip, 0.0, 1.0))[:, :3].astype(np.float32)
    # float64 positions (open3d's legacy PCD writer would round UTM coordinates to float32)
    if not write_cloud(path, np.asarray(points, np.float64), colours):
        raise PalocError(f"{path}: could not write the error-coloured map")
