"""Initial pose of the first frame in the prior map: automatic global search or refinement.

Automatic: roll and pitch come from gravity (the accelerometer at the start; level without an
IMU), so the search is over position and yaw only. Position hypotheses lie on a grid over the
map's floors (points with upward normals, histogrammed in z), at ``height`` above each floor;
each is tried at ``yaw_steps`` yaws. All hypotheses are pre-scored in ONE batched
nearest-neighbour query (share of a coarse scan subset within 0.8 m of the map), the best few are
refined by coarse-to-fine point-to-plane ICP, and the winner is accepted only if its inlier
share and rmse pass the thresholds. A given pose skips the search and goes straight to the
refinement and the same test. Failure is a ``PalocError`` that says what was tried.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np
import small_gicp  # noqa: F401  (voxel filter)
from scipy.spatial.transform import Rotation

from paloc.engine.config import InitConfig
from paloc.engine.map_factor import PriorMap
from paloc.errors import PalocError


class InitialisationError(PalocError):
    """No initial pose passed the verification test."""


@dataclass
class InitResult:
    T: np.ndarray
    method: str  # "automatic" | "given"
    fitness: float
    rmse: float
    hypotheses: int
    refined: int
    runner_up_fitness: float | None
    degenerate_axes: str = ""  # translation axes the first scan cannot fix (given pose only)

    def to_dict(self) -> dict:
        d = asdict(self)
        d["T"] = np.asarray(self.T).round(6).tolist()
        return d


def level_rotation(acc_body: np.ndarray | None) -> np.ndarray:
    """Rotation that maps the measured 'up' (specific force at rest) onto world +z, zero yaw."""
    if acc_body is None or np.linalg.norm(acc_body) < 1.0:
        return np.eye(3)
    up = acc_body / np.linalg.norm(acc_body)
    rot, _ = Rotation.align_vectors([[0, 0, 1.0]], [up])
    yaw = rot.as_euler("ZYX")[0]
    return (Rotation.from_euler("Z", -yaw) * rot).as_matrix()


def floor_heights(prior: PriorMap, bin_size: float = 0.1, min_share: float = 0.02) -> np.ndarray:
    """z of horizontal surfaces facing up that hold a noticeable share of the map."""
    up = np.abs(prior.normals[:, 2]) > 0.9
    z = prior.points[up, 2]
    if z.size == 0:
        return np.array([float(np.median(prior.points[:, 2]))])
    edges = np.arange(z.min() - bin_size, z.max() + 2 * bin_size, bin_size)
    hist, edges = np.histogram(z, edges)
    peaks = [
        i
        for i in range(len(hist))
        if hist[i] >= min_share * z.size and hist[i] == hist[max(0, i - 3) : i + 4].max()
    ]
    return np.array([(edges[i] + edges[i + 1]) / 2 for i in peaks])


def _candidates(prior: PriorMap, cfg: InitConfig) -> np.ndarray:
    """(M, 3) positions above floor points on a grid (one per occupied cell and floor)."""
    up = np.abs(prior.normals[:, 2]) > 0.9
    floor_pts = prior.points[up]
    out = []
    for h in floor_heights(prior):
        # only floors: the sensor is above them, so keep surfaces with map points above too
        near = floor_pts[np.abs(floor_pts[:, 2] - h) < 0.15]
        if len(near) == 0:
            continue
        cells = np.unique(np.floor(near[:, :2] / cfg.grid_step).astype(np.int64), axis=0)
        xy = (cells + 0.5) * cfg.grid_step
        out.append(np.column_stack([xy, np.full(len(xy), h + cfg.height)]))
    return np.vstack(out) if out else np.zeros((0, 3))


def _inlier_stats(prior: PriorMap, pts: np.ndarray, T: np.ndarray, tol: float):
    world = pts @ T[:3, :3].T + T[:3, 3]
    _, sq = prior.nearest(world)
    d = np.sqrt(np.maximum(sq, 0))
    ok = d < tol
    fitness = float(ok.mean())
    rmse = float(np.sqrt(np.mean(d[ok] ** 2))) if ok.any() else float("inf")
    return fitness, rmse


class Occupancy:
    """Voxel occupancy of the map, dilated by one voxel, as sorted int64 keys.

    Pre-scoring tens of thousands of hypotheses needs "is there map near this point" for
    millions of points, most of them far from any surface for wrong hypotheses, where exact
    KD-tree search is at its slowest; a dilated voxel lookup answers it with one searchsorted.
    """

    OFFSET = 1 << 20

    def __init__(self, points: np.ndarray, voxel: float):
        self.voxel = voxel
        ijk = np.unique(np.floor(points / voxel).astype(np.int64), axis=0)
        d = np.stack(np.meshgrid(*[np.arange(-1, 2)] * 3, indexing="ij"), -1).reshape(-1, 3)
        self.keys = np.unique(self._code((ijk[:, None, :] + d[None]).reshape(-1, 3)))

    def _code(self, ijk: np.ndarray) -> np.ndarray:
        ijk = ijk + self.OFFSET
        return (ijk[:, 0] << 42) | (ijk[:, 1] << 21) | ijk[:, 2]

    def hits(self, points: np.ndarray) -> np.ndarray:
        code = self._code(np.floor(points / self.voxel).astype(np.int64))
        idx = np.minimum(np.searchsorted(self.keys, code), len(self.keys) - 1)
        return self.keys[idx] == code


def refine(
    prior: PriorMap,
    scan_body: np.ndarray,
    T: np.ndarray,
    cfg: InitConfig,
    threads: int,
    occ: Occupancy | None = None,
):
    """Coarse-to-fine point-to-plane ICP from T (the map factor's Gauss-Newton, gates
    2.0 -> 0.25 m); returns (T, fitness, rmse) measured at 0.3 m."""
    from paloc.engine.config import MapFactorConfig
    from paloc.engine.map_factor import MapMatcher

    coarse = _downsample(scan_body, cfg.coarse_voxel)
    fine = _downsample(scan_body, cfg.coarse_voxel / 2.5)
    for pts, dist in ((coarse, 2.0), (coarse, 0.8), (fine, 0.3)):
        mcfg = MapFactorConfig(max_correspondence=dist, point_kernel=dist / 2, max_iterations=6)
        if occ is not None:  # points nowhere near the map cannot match; skip their search
            near = occ.hits(pts @ T[:3, :3].T + T[:3, 3])
            pts = pts[near] if near.sum() >= 20 else pts
        T = MapMatcher(prior, mcfg, threads).register(pts, T)[0]
    fitness, rmse = _inlier_stats(prior, fine, T, 0.3)
    return T, fitness, rmse


def _downsample(points: np.ndarray, voxel: float) -> np.ndarray:
    cloud = small_gicp.voxelgrid_sampling(np.ascontiguousarray(points, np.float64), voxel)
    return np.asarray(cloud.points())[:, :3]


def degenerate_axes(prior: PriorMap, scan_body: np.ndarray, T: np.ndarray, map_cfg) -> str:
    """Translation axes along which this scan cannot fix the pose in the map (map factor test)."""
    from paloc.engine.map_factor import MapMatcher

    m = MapMatcher(prior, map_cfg).match(scan_body, T)
    if m.mode != "partial" or m.free_directions is None:
        return ""
    free_trans = np.abs(m.free_directions[3:]).max(axis=1) > 0.5
    return "".join(a for a, f in zip("xyz", free_trans, strict=True) if f)


def _prescore(
    occ: Occupancy,
    centers: np.ndarray,
    Rs: np.ndarray,
    probe: np.ndarray,
    cand: np.ndarray,
) -> np.ndarray:
    """Share of probe points near the map for each (centre, yaw) pair in ``cand``."""
    rotated = np.einsum("yij,pj->ypi", Rs, probe)  # (yaw, point, 3)
    out = np.zeros(len(cand))
    chunk = max(1, 1_000_000 // len(probe))
    for c0 in range(0, len(cand), chunk):
        c = cand[c0 : c0 + chunk]
        world = rotated[c[:, 1]] + centers[c[:, 0]][:, None, :]
        out[c0 : c0 + chunk] = occ.hits(world.reshape(-1, 3)).reshape(len(c), -1).mean(1)
    return out


def initialise(
    prior: PriorMap,
    scan_body: np.ndarray,
    cfg: InitConfig,
    acc_body: np.ndarray | None = None,
    given: np.ndarray | None = None,
    threads: int = 2,
    map_cfg=None,
) -> InitResult:
    """Automatic search or refinement, verified; also refuses starts the first scan cannot fix
    (a featureless corridor: any position along it fits equally) and ambiguous ones (two
    distinct poses fit equally well), instead of returning an arbitrary one."""
    if map_cfg is None:
        from paloc.engine.config import MapFactorConfig

        map_cfg = MapFactorConfig()
    if given is not None:
        T, fit, rmse = refine(prior, scan_body, np.asarray(given, float), cfg, threads)
        if fit < cfg.min_fitness or rmse > cfg.max_rmse:
            raise InitialisationError(
                f"initial pose: the given pose does not fit the map after refinement "
                f"(inlier share {fit:.2f} < {cfg.min_fitness} "
                f"or rmse {rmse:.3f} m > {cfg.max_rmse})"
            )
        axes = degenerate_axes(prior, scan_body, T, map_cfg)
        return InitResult(T, "given", fit, rmse, 1, 1, None, axes)

    R0 = level_rotation(acc_body)
    centers = _candidates(prior, cfg)
    if len(centers):  # the sensor cannot be inside a wall or an object
        _, sq = prior.nearest(centers)
        centers = centers[np.asarray(sq) > 0.3**2]
    if len(centers) == 0:
        raise InitialisationError("initial pose: the map has no floor-like surface to search over")
    yaws = np.arange(cfg.yaw_steps) * 2 * np.pi / cfg.yaw_steps
    Rs = np.stack([Rotation.from_euler("Z", y).as_matrix() @ R0 for y in yaws])
    coarse = _downsample(scan_body, cfg.coarse_voxel)
    rng = np.random.default_rng(0)
    # near points first: a yaw or position off by half a grid step moves them least
    near = coarse[np.linalg.norm(coarse, axis=1) < cfg.probe_range]
    pool = near if len(near) >= 32 else coarse
    probe = pool[rng.choice(len(pool), size=min(len(pool), cfg.probe_points), replace=False)]
    # stage A: a quarter of the probe on every (centre, yaw); stage B: all of it on the best 5 %
    cand = np.stack(np.meshgrid(np.arange(len(centers)), np.arange(len(yaws)), indexing="ij"), -1)
    cand = cand.reshape(-1, 2)
    occ = Occupancy(prior.points, cfg.probe_tolerance / 2)
    score_a = _prescore(occ, centers, Rs, probe[: max(16, len(probe) // 4)], cand)
    keep = cand[np.argsort(score_a)[::-1][: max(400, len(cand) // 10)]]
    score_b = _prescore(occ, centers, Rs, probe, keep)
    order = keep[np.argsort(score_b)[::-1][: cfg.max_hypotheses_refined]]
    n_tried = len(cand)
    results = []
    for ci, yi in order:
        T = np.eye(4)
        T[:3, :3] = Rs[yi]
        T[:3, 3] = centers[ci]
        results.append(refine(prior, scan_body, T, cfg, threads, occ))
    results.sort(key=lambda r: (r[1], -r[2]), reverse=True)
    T, fit, rmse = results[0]
    runner = next((r[1] for r in results[1:] if np.linalg.norm(r[0][:3, 3] - T[:3, 3]) > 1.0), None)
    if fit < cfg.min_fitness or rmse > cfg.max_rmse:
        raise InitialisationError(
            f"initial pose: no hypothesis fits the map ({n_tried} tried, best inlier share "
            f"{fit:.2f} < {cfg.min_fitness} or rmse {rmse:.3f} m > {cfg.max_rmse}); does the map "
            "cover the start of the sequence? Give --initial-pose to help"
        )
    if runner is not None and runner > fit - cfg.ambiguity_margin:
        raise InitialisationError(
            f"initial pose: ambiguous, two distinct poses fit the map equally (inlier share "
            f"{fit:.3f} and {runner:.3f}); give --initial-pose"
        )
    axes = degenerate_axes(prior, scan_body, T, map_cfg)
    if axes:
        raise InitialisationError(
            f"initial pose: the first scan cannot fix the position along {axes} (degenerate "
            "place, e.g. a featureless corridor); give --initial-pose"
        )
    return InitResult(T, "automatic", fit, rmse, int(n_tried), len(order), runner)


def parse_initial_pose(text: str | None = None, path: str | None = None) -> np.ndarray | None:
    """'x y z roll pitch yaw' (m, rad) or a 4x4 text file -> 4x4 body pose in the map."""
    from paloc.errors import ConfigError, InputFileError

    if text is not None and path is not None:
        raise ConfigError("--initial-pose", "give either --initial-pose or --initial-pose-file")
    if text is not None:
        try:
            vals = [float(v) for v in text.replace(",", " ").split()]
        except ValueError as error:
            raise ConfigError("--initial-pose", f"not numbers: {text!r}") from error
        if len(vals) != 6:
            raise ConfigError(
                "--initial-pose", f"need 6 numbers 'x y z roll pitch yaw', got {len(vals)}"
            )
        T = np.eye(4)
        T[:3, :3] = Rotation.from_euler("ZYX", vals[5:2:-1]).as_matrix()
        T[:3, 3] = vals[:3]
        return T
    if path is not None:
        try:
            T = np.loadtxt(path, dtype=float).reshape(-1)
        except (OSError, ValueError) as error:
            raise InputFileError(path, f"cannot read a 4x4 matrix ({error})") from error
        if T.size not in (12, 16):
            raise InputFileError(path, f"expected a 4x4 (or 3x4) matrix, got {T.size} numbers")
        M = np.eye(4)
        M[: T.size // 4] = T.reshape(-1, 4)
        if not np.allclose(M[:3, :3] @ M[:3, :3].T, np.eye(3), atol=1e-3):
            raise InputFileError(path, "the rotation part is not orthonormal")
        return M
    return None
