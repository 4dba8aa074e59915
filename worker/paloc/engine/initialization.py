"""Initial pose of the first frame in the prior map: automatic global search or refinement.

Automatic: roll and pitch come from gravity (the accelerometer at the start; level without an
IMU), so the search is over position and yaw only. Position hypotheses lie on a grid over the
map's floors, found per grid cell (points with upward normals, grouped by height: ramps and
several storeys included), at ``height`` above each floor; each is tried at ``yaw_steps`` yaws.
All hypotheses are pre-scored against a dilated voxel occupancy of the map (share of a probe
of near, non-ground scan points that land near the map), coarse then fine, the best few are
refined by coarse-to-fine point-to-plane ICP, and the winner is accepted only if its inlier
share and rmse pass the thresholds, no distinct runner-up fits as well, and the scan pulls a
shifted pose back along every translation direction. A given pose skips the search and goes
straight to the refinement and the same tests. Failure is a ``PalocError`` that says what was
tried.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field

import numpy as np
import small_gicp
from scipy.spatial.transform import Rotation

from paloc.core.geometry import pose_matrix
from paloc.engine.config import InitConfig, MapFactorConfig
from paloc.engine.map_factor import MapMatcher, PriorMap
from paloc.errors import PalocError

# The search's structure (its tuning values are in ``InitConfig``): refinement stages (gate m,
# scan resolution), the occupancy grids shared by the gates, and the tolerance of the fitness
# bound before refinement stages 2 and 3.
REFINE_STAGES = ((2.0, "coarse"), (0.8, "coarse"), (0.3, "fine"))
MAX_ALTERNATIVES = 8  # other places kept for confirming a start
OCCUPANCY_VOXELS = (0.5, 1.0, 2.0)
PRUNE_TOL = (2.0, 1.0)


class InitialisationError(PalocError):
    """No initial pose passed the verification test."""


class DegenerateStartError(InitialisationError):
    """The first scan fits the map at several places or along a whole line (a featureless
    corridor), so it cannot fix the start by itself.

    ``candidates`` holds one refined pose per family of equal fits (one per yaw and lateral
    place); each is right up to a slide along ``directions`` (world unit vectors; none when
    the places are discrete). A later scan that sees more can tell them apart
    (``relocalise``).
    """

    def __init__(self, message: str, candidates: list[np.ndarray], directions: list[np.ndarray]):
        super().__init__(message)
        self.candidates = candidates
        self.directions = directions


@dataclass
class Region:
    """Where a lost run can be, from its prediction: within ``radius`` of ``position`` (and
    1.5 m in height) and ``yaw_tolerance`` of ``yaw`` (rad). The IMU cannot be fooled by what
    the scans show, so a place outside its drift envelope is not the run's, however well the
    scan fits there."""

    position: np.ndarray
    radius: float
    yaw: float
    yaw_tolerance: float
    height_tolerance: float = 1.5

    def contains(self, T: np.ndarray) -> bool:
        d = np.asarray(T[:3, 3]) - self.position
        dyaw = abs(np.angle(np.exp(1j * (np.arctan2(T[1, 0], T[0, 0]) - self.yaw))))
        return bool(
            np.linalg.norm(d[:2]) <= self.radius
            and abs(d[2]) <= self.height_tolerance
            and dyaw <= self.yaw_tolerance
        )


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
    # other distinct places that fit well (refined poses, best first): where the run may be if
    # its start is not confirmed by the first seconds of tracking
    alternatives: list = field(default_factory=list)
    # a distinct place fits within ``confirm_margin``: later scans must confirm this one
    tentative: bool = False

    def to_dict(self) -> dict:
        d = asdict(self)
        d["T"] = np.asarray(self.T).round(6).tolist()
        d.pop("alternatives")
        return d


def level_rotation(acc_body: np.ndarray | None) -> np.ndarray:
    """Rotation that maps the measured 'up' (specific force at rest) onto world +z, zero yaw."""
    if acc_body is None or np.linalg.norm(acc_body) < 1.0:
        return np.eye(3)
    up = acc_body / np.linalg.norm(acc_body)
    rot, _ = Rotation.align_vectors([[0, 0, 1.0]], [up])
    yaw = rot.as_euler("ZYX")[0]
    return (Rotation.from_euler("Z", -yaw) * rot).as_matrix()


def floor_cells(
    prior: PriorMap, grid_step: float, floor_bin: float = 1.0, min_points: int = 10
) -> np.ndarray:
    """(M, 3): for each grid cell and each floor in it, the mean floor point of the cell.

    Floors are found per cell rather than as global heights so that ramps, terrain and
    several storeys all get hypotheses; points with vertical normals closer than
    ``floor_bin`` in z are one floor (split bins of one floor are merged afterwards). The mean
    rather than the cell centre keeps a hypothesis inside a passage narrower than the grid
    (a centre 0.2 m from its wall would be dropped as inside the map).
    """
    up = np.abs(prior.normals[:, 2]) > 0.9
    pts = prior.points[up]
    if len(pts) == 0:
        return np.zeros((0, 3))
    key = np.column_stack(
        [np.floor(pts[:, :2] / grid_step), np.floor(pts[:, 2] / floor_bin)]
    ).astype(np.int64)
    lo = key.min(axis=0)
    span = key.max(axis=0) - lo + 1
    code = ((key[:, 0] - lo[0]) * span[1] + (key[:, 1] - lo[1])) * span[2] + (key[:, 2] - lo[2])
    ucode, inv, count = np.unique(code, return_inverse=True, return_counts=True)
    mean = np.stack([np.bincount(inv.ravel(), weights=pts[:, i]) for i in range(3)], 1)
    mean /= count[:, None]
    keep = count >= min_points
    if not keep.any():  # no cell holds a floor (a map of scattered points)
        return np.zeros((0, 3))
    cell, mean = ucode[keep] // span[2], mean[keep]
    order = np.lexsort((mean[:, 2], cell))
    cell, mean = cell[order], mean[order]
    dup = np.concatenate([[False], (cell[1:] == cell[:-1]) & (np.diff(mean[:, 2]) < 0.5)])
    return mean[~dup]


def _candidates(prior: PriorMap, cfg: InitConfig, region: Region | None = None) -> np.ndarray:
    """(M, 3) sensor positions ``height`` above every floor cell, not inside the map;
    with a ``region``, only those in it."""
    floors = floor_cells(prior, cfg.grid_step, cfg.floor_bin, cfg.floor_min_points)
    centers = floors + [0.0, 0.0, cfg.height]
    if region is not None and len(centers):
        c = np.asarray(region.position, float)
        # the grid holds one hypothesis per cell: keep the cells the radius touches
        near = np.linalg.norm(centers[:, :2] - c[:2], axis=1) <= region.radius + cfg.grid_step
        level = np.abs(centers[:, 2] - c[2]) <= region.height_tolerance + cfg.height
        centers = centers[near & level]
    if len(centers):  # the sensor cannot be inside a wall or an object
        _, sq = prior.nearest(centers)
        centers = centers[sq > 0.3**2]
    return centers


def verifier(prior: PriorMap, cfg: InitConfig, threads: int) -> _Verifier:
    """The map's verifier for this configuration, built once: its occupancy grids and coarse
    map cost a second on a large map, and relocalisation asks for them again and again."""
    key = (cfg.model_dump_json(), threads)
    cache = prior.caches.setdefault("verifier", {})
    if key not in cache:
        cache[key] = _Verifier(prior, cfg, threads)
    return cache[key]


class Occupancy:
    """Voxel occupancy of the map, dilated by one voxel: is there map within ~1 voxel of p?

    Pre-scoring tens of thousands of hypotheses asks this for millions of points, most of them
    far from any surface for wrong hypotheses, where exact KD-tree search is at its slowest.
    A dense boolean grid over the map's bounding box answers with one gather per point (padded
    by two empty cells so clipped out-of-box points miss); maps too large for ``max_cells``
    fall back to sorted int64 keys and one searchsorted.
    """

    OFFSET = 1 << 20

    def __init__(self, points: np.ndarray, voxel: float, max_cells: int = 64_000_000):
        self.voxel = voxel
        ijk = np.floor(points / voxel).astype(np.int64)
        self.lo = ijk.min(axis=0) - 2
        self.shape = ijk.max(axis=0) - self.lo + 3
        self.grid: np.ndarray | None = None
        self.keys: np.ndarray | None = None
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

    def _code(self, ijk: np.ndarray) -> np.ndarray:
        ijk = ijk + self.OFFSET
        return (ijk[:, 0] << 42) | (ijk[:, 1] << 21) | ijk[:, 2]

    def hits(self, points: np.ndarray) -> np.ndarray:
        ijk = np.floor(points / self.voxel).astype(np.int64)
        if self.grid is not None:
            ijk = np.clip(ijk - self.lo, 0, self.shape - 1)
            return self.grid[ijk @ self.strides]
        code = self._code(ijk)
        idx = np.minimum(np.searchsorted(self.keys, code), len(self.keys) - 1)
        return self.keys[idx] == code


class _Scan:
    """The first scan at the resolutions the search uses, computed once."""

    def __init__(self, scan_body: np.ndarray, cfg: InitConfig):
        self.full = np.ascontiguousarray(scan_body, dtype=np.float64)
        self.coarse = _downsample(self.full, cfg.coarse_voxel)
        self.fine = _downsample(self.full, cfg.coarse_voxel / 2.5)


class _Verifier:
    """Refinement and the acceptance measurements, with occupancy pre-filters per gate so the
    KD-tree is only asked about points that can have a map point within the gate."""

    def __init__(self, prior: PriorMap, cfg: InitConfig, threads: int):
        self.prior = prior
        self.cfg = cfg
        self.threads = threads
        self._occ: dict[float, Occupancy] = {}
        self._coarse_map: PriorMap | None = None

    def occupancy(self, tol: float) -> Occupancy:
        """Occupancy with a hit for every point within ``tol`` of the map (voxel >= tol, one of
        a few sizes so that the gates share grids)."""
        voxel = next((v for v in OCCUPANCY_VOXELS if v >= tol), tol)
        if voxel not in self._occ:
            self._occ[voxel] = Occupancy(self.prior.points, voxel)
        return self._occ[voxel]

    def coarse_map(self) -> PriorMap:
        """The map at the coarse scan's resolution: the wide gates of the first refinement
        stages search a ball of up to 2 m, which is slow in the full-resolution KD-tree."""
        if self._coarse_map is None:
            voxel = self.cfg.coarse_voxel / 2
            self._coarse_map = PriorMap(self.prior.points, voxel, 10, self.threads)
        return self._coarse_map

    def _near(self, pts: np.ndarray, T: np.ndarray, tol: float) -> np.ndarray:
        near = self.occupancy(tol).hits(pts @ T[:3, :3].T + T[:3, 3])
        return pts[near] if near.sum() >= 20 else pts

    def register(self, pts: np.ndarray, T: np.ndarray, gate: float) -> np.ndarray:
        """The map factor's Gauss-Newton at one gate; wide gates on the coarse map."""
        mcfg = MapFactorConfig(max_correspondence=gate, point_kernel=gate / 2, max_iterations=6)
        prior = self.coarse_map() if gate > 2 * self.cfg.fit_gate else self.prior
        # points beyond about half the gate rarely pull and are the slow KD-tree queries
        return MapMatcher(prior, mcfg, self.threads).register(self._near(pts, T, gate / 2), T)[0]

    def refine(
        self, scan: _Scan, T: np.ndarray, skip_below: float = 0.0
    ) -> tuple[np.ndarray, float, float]:
        """Coarse-to-fine point-to-plane ICP from T (the map factor's Gauss-Newton, gates
        2.0 -> 0.3 m); returns (T, fitness, rmse) measured at ``fit_gate``.

        Before each later stage, the share of fine points within ``PRUNE_TOL`` of the map
        bounds the fitness the remaining stages can reach (they move the pose by less than
        that tolerance minus the fit gate); below ``skip_below`` (a better hypothesis is
        known) the rest is skipped and the bound is returned as the fitness with an infinite
        rmse.
        """
        for stage, (gate, which) in enumerate(REFINE_STAGES):
            if stage > 0 and skip_below > 0:
                world = scan.fine @ T[:3, :3].T + T[:3, 3]
                bound = float(self.occupancy(PRUNE_TOL[stage - 1]).hits(world).mean())
                if bound < skip_below:
                    return T, bound, float("inf")
            T = self.register(getattr(scan, which), T, gate)
        return (T, *self.fit(scan.fine, T))

    def fit(self, pts: np.ndarray, T: np.ndarray) -> tuple[float, float]:
        """Inlier share within ``fit_gate`` and their rmse."""
        gate = self.cfg.fit_gate
        world = pts @ T[:3, :3].T + T[:3, 3]
        near = self.occupancy(gate).hits(world)
        d = np.full(len(pts), np.inf)
        if near.any():
            _, sq = self.prior.nearest(world[near])
            d[near] = np.sqrt(np.maximum(sq, 0))
        ok = d < gate
        rmse = float(np.sqrt(np.mean(d[ok] ** 2))) if ok.any() else float("inf")
        return float(ok.mean()), rmse

    def _translation_information(self, scan: _Scan, T: np.ndarray):
        """Eigen-decomposition of the point-to-plane information on the position (rotation
        marginalised out), body frame, weakest first; None with too few correspondences."""
        gate = self.cfg.fit_gate
        pts = self._near(scan.fine, T, gate)
        a = MapMatcher(self.prior, MapFactorConfig()).associate(pts, T, gate)
        n_b, _ = MapMatcher.residuals(a, T)
        if len(n_b) < 6:
            return None
        J = np.hstack([np.cross(a.points, n_b), n_b])
        H = J.T @ J
        H_tt = H[3:, 3:] - H[3:, :3] @ np.linalg.pinv(H[:3, :3]) @ H[:3, 3:]
        return np.linalg.eigh(H_tt)

    def weak_directions(self, scan: _Scan, T: np.ndarray) -> list[np.ndarray]:
        """World directions along which the scan's geometry is weak (information below
        ``weak_ratio`` of the strongest): a corridor's axis wherever along it T lies."""
        eig = self._translation_information(scan, T)
        if eig is None:
            return [T[:3, i] for i in range(3)]
        w, U = eig
        return [
            T[:3, :3] @ u
            for lam, u in zip(w, U.T, strict=True)
            if lam < self.cfg.weak_ratio * w[-1]
        ]

    def free_directions(self, scan: _Scan, T: np.ndarray) -> list[tuple[str, np.ndarray]]:
        """Directions (body axis letter, world unit vector) along which the scan cannot fix
        the position.

        The test asks the question directly: shifted by ``pull_shift`` along the weakest
        principal direction of the translation information and any other weak one (and
        against it), does the registration bring the pose back? In a featureless corridor
        nothing pulls along the corridor and the shifted pose stays; a few metres of end wall
        or a door frame pull it back. This uses every fine scan point at full range, not the
        per-frame factor's thinned scan and its count ratio, which flags starts that are in
        fact determined. It is a local
        test: a wrong pose can sit in a basin of its own, which is why a weak fit is also
        searched along its weak directions (``slide``) before it is accepted.
        """
        eig = self._translation_information(scan, T)
        if eig is None:
            return [(axis, T[:3, i]) for i, axis in enumerate("xyz")]
        w, U = eig
        cfg = self.cfg
        free = []
        for lam, u in zip(w, U.T, strict=True):
            if lam >= cfg.weak_ratio * w[-1] and lam > w[0]:
                continue  # well above the weakest: the scan's own planes pull it back
            d = T[:3, :3] @ u
            for sign in (1.0, -1.0):
                T_s = T.copy()
                T_s[:3, 3] += sign * cfg.pull_shift * d
                for gate in (0.8, cfg.fit_gate):
                    T_s = self.register(scan.fine, T_s, gate)
                if abs(float((T_s[:3, 3] - T[:3, 3]) @ d)) > cfg.pull_back:
                    free.append(("xyz"[int(np.argmax(np.abs(u)))], d))
                    break
        return free

    def unpulled_axes(self, scan: _Scan, T: np.ndarray) -> str:
        """Body axes (x, y, z) along which the scan cannot fix the position."""
        return "".join(sorted({axis for axis, _ in self.free_directions(scan, T)}))

    def slide(self, scan: _Scan, T: np.ndarray, d: np.ndarray, skip_below: float = 0.0) -> list:
        """Refined poses along the free world direction ``d`` of a degenerate fit.

        Where the scan fits anywhere along a corridor, the few points that tell the places
        apart (an end wall 20 m behind, a door) are too far for the probe and rarely decide
        which of many equal hypotheses gets refined; a 1-D scan of the whole map along ``d``
        with every fine point finds the offsets where they fit, and those are refined.
        """
        lo, hi = self.prior.points.min(axis=0), self.prior.points.max(axis=0)
        extent = float(np.linalg.norm(hi - lo))
        offsets = np.arange(-extent, extent, self.cfg.slide_step)
        pos = T[:3, 3] + offsets[:, None] * d
        offsets = offsets[np.all((pos >= lo) & (pos <= hi), axis=1)]
        world = scan.fine @ T[:3, :3].T + T[:3, 3]
        occ = self.occupancy(self.cfg.probe_tolerance / 2)
        chunk = max(1, 1_000_000 // max(len(world), 1))
        scores = np.concatenate(
            [
                occ.hits((world[None] + offsets[i : i + chunk, None, None] * d).reshape(-1, 3))
                .reshape(-1, len(world))
                .mean(axis=1)
                for i in range(0, len(offsets), chunk)
            ]
        )
        picks: list[int] = []
        for i in np.argsort(scores)[::-1]:
            if all(abs(offsets[i] - offsets[j]) > 1.0 for j in picks):
                picks.append(int(i))
            if len(picks) == self.cfg.slide_refined:
                break
        out = []
        for i in picks:
            T_s = T.copy()
            T_s[:3, 3] += offsets[i] * d
            out.append(self.refine(scan, T_s, skip_below))
        return out


def refine(
    prior: PriorMap,
    scan_body: np.ndarray,
    T: np.ndarray,
    cfg: InitConfig,
    threads: int,
):
    """Coarse-to-fine refinement of one pose; returns (T, fitness, rmse)."""
    return verifier(prior, cfg, threads).refine(_Scan(scan_body, cfg), np.asarray(T, float))


def _downsample(points: np.ndarray, voxel: float) -> np.ndarray:
    cloud = small_gicp.voxelgrid_sampling(np.ascontiguousarray(points, np.float64), voxel)
    return np.asarray(cloud.points())[:, :3]


def _probe(coarse: np.ndarray, R0: np.ndarray, cfg: InitConfig) -> np.ndarray:
    """Probe points: near ones first (a yaw or position off by half a grid step moves them
    least), and not the floor below the sensor (it fits every hypothesis on a floor alike)."""
    levelled_z = coarse @ R0[2]
    rng_ = np.linalg.norm(coarse, axis=1)
    for mask in (
        (rng_ < cfg.probe_range) & (levelled_z > -cfg.ground_below),
        levelled_z > -cfg.ground_below,
        rng_ < cfg.probe_range,
    ):
        if mask.sum() >= 32:
            pool = coarse[mask]
            break
    else:
        pool = coarse
    rng = np.random.default_rng(0)
    return pool[rng.choice(len(pool), size=min(len(pool), cfg.probe_points), replace=False)]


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


def _yaw_rotations(yaws: np.ndarray, R0: np.ndarray) -> np.ndarray:
    c, s_ = np.cos(yaws), np.sin(yaws)
    Rz = np.zeros((len(yaws), 3, 3))
    Rz[:, 0, 0], Rz[:, 0, 1], Rz[:, 1, 0], Rz[:, 1, 1], Rz[:, 2, 2] = c, -s_, s_, c, 1.0
    return Rz @ R0


def _search(
    occ: Occupancy,
    centers: np.ndarray,
    R0: np.ndarray,
    probe: np.ndarray,
    cfg: InitConfig,
    region: Region | None = None,
) -> tuple[list[np.ndarray], int]:
    """Start poses for refinement, best pre-score first, and the number of hypotheses.

    Stage A: a quarter of the probe on every (centre, yaw). Stage B: the whole probe on the
    best 10 %, each also shifted by a quarter grid step along x and y and turned by a third of
    a yaw step (15 variants): a start between grid nodes and yaws scores low on all of them
    at a 0.5-1 m tolerance (a campus miss), and the best variant is the one refined.
    """
    step = 2 * np.pi / cfg.yaw_steps
    yaws = np.arange(cfg.yaw_steps) * step
    if region is not None and region.yaw_tolerance < np.pi:
        off = np.abs(np.angle(np.exp(1j * (yaws - region.yaw))))
        near = off <= region.yaw_tolerance + step / 2
        yaws = yaws[near] if near.any() else yaws[[int(np.argmin(off))]]
    cand = np.stack(np.meshgrid(np.arange(len(centers)), np.arange(len(yaws)), indexing="ij"), -1)
    cand = cand.reshape(-1, 2)
    score_a = _prescore(
        occ, centers, _yaw_rotations(yaws, R0), probe[: max(16, len(probe) // 4)], cand
    )
    keep = cand[np.argsort(score_a)[::-1][: max(400, len(cand) // 10)]]
    d = cfg.grid_step / 4  # the variants cover the cell: a start can lie at its corner
    shifts = np.array(
        [[0, 0, 0], [d, 0, 0], [-d, 0, 0], [0, d, 0], [0, -d, 0],
         [d, d, 0], [d, -d, 0], [-d, d, 0], [-d, -d, 0]],
        dtype=float,
    )  # fmt: skip
    turns = np.array([0.0, step / 3, -step / 3])
    v_centers = (centers[keep[:, 0]][:, None, :] + shifts[None]).reshape(-1, 3)
    v_yaws = (yaws[keep[:, 1]][:, None] + turns[None]).reshape(-1)
    pairs = np.stack(
        np.meshgrid(np.arange(len(shifts)), np.arange(len(turns)), indexing="ij"), -1
    ).reshape(-1, 2)  # (variant, [shift, turn])
    k = np.arange(len(keep))[:, None]
    v_cand = np.stack(
        [k * len(shifts) + pairs[None, :, 0], k * len(turns) + pairs[None, :, 1]], -1
    ).reshape(-1, 2)
    Rs = _yaw_rotations(v_yaws, R0)
    score_b = _prescore(occ, v_centers, Rs, probe, v_cand).reshape(len(keep), -1)
    best_variant = score_b.argmax(axis=1)
    order = np.argsort(score_b.max(axis=1))[::-1][: max(cfg.aligned_hypotheses, 1)]
    starts = []
    for i in order:
        ci, yi = v_cand[i * len(pairs) + best_variant[i]]
        starts.append(pose_matrix(Rs[yi], v_centers[ci]))
    return starts, len(cand)


def _aligned(ver: _Verifier, probe: np.ndarray, starts: list, cfg: InitConfig) -> list:
    """Stage C: the best pre-scored hypotheses, each aligned by a few point-to-plane steps
    of the probe on the coarse map and ranked by the probe's fit at the fit gate; the best
    ``max_hypotheses_refined`` are refined in full.

    Indoors, walls and clutter are within a metre of almost everywhere: on a large building
    the pre-score at its 1 m tolerance gave a hundred wrong places 0.95-1.0 and the true one,
    a grid node 0.9 m off, 0.84 (316th). At the fit gate the wrong ones fit ~0.2 and the true
    one 0.9, but only once aligned.
    """
    if len(starts) <= cfg.max_hypotheses_refined:
        return starts
    scored = []
    for T in starts:
        T_a = ver.register(probe, T, 1.0)
        scored.append((ver.fit(probe, T_a)[0], T_a))
    scored.sort(key=lambda s: s[0], reverse=True)
    return [T for _, T in scored[: cfg.max_hypotheses_refined]]


def _refined(ver: _Verifier, scan: _Scan, starts: list, aligned: list, cfg, margin) -> list:
    """(T, fitness, rmse) of the aligned hypotheses refined in full; when none of them fits,
    the pre-score's best as they were too: outdoors a sparse probe can align away from the
    true place (a quadruped's low VLP-16 on a campus), where the pre-score's ranking held it.
    Only then, so that a start found by stage C is judged against the same runner-ups."""
    results: list = []
    for T in aligned:
        results.append(ver.refine(scan, T, _skip_below(results, cfg, margin)))
    if aligned is not starts and max(r[1] for r in results) < cfg.min_fitness:
        for T in starts[: cfg.max_hypotheses_refined]:
            results.append(ver.refine(scan, T, _skip_below(results, cfg, margin)))
    return results


def degenerate_axes(
    prior: PriorMap, scan_body: np.ndarray, T: np.ndarray, cfg: InitConfig | None = None
) -> str:
    """Translation axes along which this scan cannot fix the pose in the map."""
    cfg = cfg or InitConfig()
    return verifier(prior, cfg, prior.threads).unpulled_axes(_Scan(scan_body, cfg), T)


def initialise(
    prior: PriorMap,
    scan_body: np.ndarray,
    cfg: InitConfig,
    acc_body: np.ndarray | None = None,
    given: np.ndarray | None = None,
    threads: int = 2,
    region: Region | None = None,
    confirm: bool = False,
) -> InitResult:
    """Automatic search or refinement, verified; also refuses starts the first scan cannot fix
    (a featureless corridor: any position along it fits equally) and ambiguous ones (two
    distinct poses fit equally well), instead of returning an arbitrary one.

    ``region`` restricts the automatic search, and the poses it accepts, to where a lost run
    can be (its relocalisation around the prediction). ``confirm``: a start that is not
    clearly better than a distinct runner-up (``confirm_margin``) is returned ``tentative``,
    with the other places that fit as ``alternatives``, for later scans to confirm (a hall of
    identical pillars fits the first scan at several of them).
    """
    ver = verifier(prior, cfg, threads)
    scan = _Scan(scan_body, cfg)
    if given is not None:
        T, fit, rmse = ver.refine(scan, np.asarray(given, float))
        if fit < cfg.min_fitness or rmse > cfg.max_rmse:
            raise InitialisationError(
                f"initial pose: the given pose does not fit the map after refinement "
                f"(inlier share {fit:.2f} < {cfg.min_fitness} "
                f"or rmse {rmse:.3f} m > {cfg.max_rmse})"
            )
        return InitResult(T, "given", fit, rmse, 1, 1, None, ver.unpulled_axes(scan, T))

    R0 = level_rotation(acc_body)
    centers = _candidates(prior, cfg, region)
    if len(centers) == 0:
        where = " near the prediction" if region is not None else ""
        raise InitialisationError(
            f"initial pose: the map has no floor-like surface to search over{where}"
        )
    probe = _probe(scan.coarse, R0, cfg)
    occ = ver.occupancy(cfg.probe_tolerance / 2)
    starts, n_tried = _search(occ, centers, R0, probe, cfg, region)
    margin = cfg.confirm_margin if confirm else cfg.ambiguity_margin
    results = _refined(ver, scan, starts, _aligned(ver, probe, starts, cfg), cfg, margin)
    if region is not None:  # a refinement may slide out of the envelope: not the run's place
        results = [r for r in results if region.contains(r[0])]
        if not results:
            raise InitialisationError("relocalisation: no hypothesis stays near the prediction")
    results.sort(key=lambda r: (r[1], -r[2]), reverse=True)
    if results[0][1] >= cfg.min_fitness and ver.weak_directions(scan, results[0][0]):
        results = _search_along_weak_directions(ver, scan, results, cfg, margin)
    T, fit, rmse = results[0]
    runner = _runner_up(results)
    if fit < cfg.min_fitness or rmse > cfg.max_rmse:
        raise InitialisationError(
            f"initial pose: no hypothesis fits the map ({n_tried} tried, best inlier share "
            f"{fit:.2f} < {cfg.min_fitness} or rmse {rmse:.3f} m > {cfg.max_rmse}); does the map "
            "cover the start of the sequence? Give --initial-pose to help"
        )
    if runner is not None and runner > fit - cfg.ambiguity_margin:
        directions = ver.weak_directions(scan, T)
        raise DegenerateStartError(
            f"initial pose: ambiguous, two distinct poses fit the map equally (inlier share "
            f"{fit:.3f} and {runner:.3f}); give --initial-pose",
            _families(results, directions, margin),
            directions,
        )
    free = ver.free_directions(scan, T)
    if free:
        axes = "".join(sorted({axis for axis, _ in free}))
        raise DegenerateStartError(
            f"initial pose: the first scan cannot fix the position along {axes} (degenerate "
            "place, e.g. a featureless corridor); give --initial-pose",
            _families(results, [d for _, d in free], margin),
            [d for _, d in free],
        )
    tentative = runner is not None and runner > fit - margin
    alternatives = _families(results, [], margin if tentative else fit - cfg.min_fitness)
    return InitResult(
        T,
        "automatic",
        fit,
        rmse,
        int(n_tried),
        len(results),
        runner,
        alternatives=alternatives[1 : 1 + MAX_ALTERNATIVES],
        tentative=tentative,
    )


def _families(results: list, directions: list[np.ndarray], margin: float) -> list[np.ndarray]:
    """One pose per family of fits within ``margin`` of the best (best first): poses that
    differ only by a slide along ``directions`` are one family."""
    best = results[0][1]
    out: list[np.ndarray] = []
    for T, fit, rmse in results:
        if fit < best - margin or not np.isfinite(rmse):
            continue
        for S in out:
            off = T[:3, 3] - S[:3, 3]
            for d in directions:
                off = off - (off @ d) * d
            if yaw_between(T, S) < 0.2 and np.linalg.norm(off) < 0.5:
                break
        else:
            out.append(T)
    return out


def relocalise(
    prior: PriorMap,
    scan_body: np.ndarray,
    starts: list[tuple[np.ndarray, list[np.ndarray]]],
    cfg: InitConfig,
    threads: int = 2,
    family_margin: float | None = None,
) -> InitResult | None:
    """The pose of a later scan of a run whose start was not certain, or None while it is
    not yet certain.

    ``starts``: (pose estimate, world directions it may be off along) per family of the
    start; each is refined and slid along its directions, and the result must pass the same
    tests as the first scan (fit, no equal runner-up, pulled back along every direction).
    A distinct place reached from another family must fit less well by ``family_margin``
    (default the ambiguity margin): two places that fit a later scan alike are no vote.
    """
    ver = verifier(prior, cfg, threads)
    scan = _Scan(scan_body, cfg)
    results: list = []
    family: list[int] = []
    for i, (T, directions) in enumerate(starts):
        results.append(ver.refine(scan, np.asarray(T, float), _skip_below(results, cfg)))
        for d in directions:
            results += ver.slide(scan, np.asarray(T, float), d, _skip_below(results, cfg))
        family += [i] * (len(results) - len(family))
    order = sorted(range(len(results)), key=lambda j: (results[j][1], -results[j][2]), reverse=True)
    results, family = [results[j] for j in order], [family[j] for j in order]
    T, fit, rmse = results[0]
    runner = _runner_up([r for r, f in zip(results, family, strict=True) if f == family[0]])
    if fit < cfg.min_fitness or rmse > cfg.max_rmse:
        return None
    if runner is not None and runner > fit - cfg.ambiguity_margin:
        return None
    margin = cfg.ambiguity_margin if family_margin is None else family_margin
    others = [
        r[1]
        for r, f in zip(results, family, strict=True)
        if f != family[0]
        and (np.linalg.norm(r[0][:3, 3] - T[:3, 3]) > 1.0 or yaw_between(r[0], T) > 0.2)
    ]
    if others and max(others) > fit - margin:
        return None
    if ver.unpulled_axes(scan, T):
        return None
    return InitResult(T, "deferred", fit, rmse, len(results), len(results), runner)


def _runner_up(results: list) -> float | None:
    """Fitness of the best result more than 1 m from the first (best) one."""
    T = results[0][0]
    return next((r[1] for r in results[1:] if np.linalg.norm(r[0][:3, 3] - T[:3, 3]) > 1.0), None)


def yaw_between(A: np.ndarray, B: np.ndarray) -> float:
    """Absolute yaw difference of two poses, rad."""
    d = np.arctan2(A[1, 0], A[0, 0]) - np.arctan2(B[1, 0], B[0, 0])
    return float(abs(np.angle(np.exp(1j * d))))


def _skip_below(results: list, cfg: InitConfig, margin: float | None = None) -> float:
    """Fitness a hypothesis must be able to reach to matter: neither the best nor a runner-up
    close enough (``margin``, default the ambiguity margin) to make the start ambiguous."""
    best = max((r[1] for r in results if np.isfinite(r[2])), default=0.0)
    margin = cfg.ambiguity_margin if margin is None else margin
    return max(best - margin - cfg.prune_slack, 0.0)


def _search_along_weak_directions(
    ver: _Verifier, scan: _Scan, results: list, cfg: InitConfig, margin: float
) -> list:
    """The best fit is weak along some direction (a corridor): slide each distinct-yaw good
    fit along its weak directions and return all refined poses, best first. Where the scan
    fits anywhere along the line, the hypotheses the pre-score picked are arbitrary points
    of it; the slide finds the place where the few distinguishing points fit too, or many
    equal places (refused as ambiguous or degenerate). Both yaws of a symmetric corridor are
    slid, so a mirror place that fits as well still trips the ambiguity test."""
    best_fit = results[0][1]
    seeds: list[np.ndarray] = []
    for T, fit, _ in results:
        yaw = np.arctan2(T[1, 0], T[0, 0])
        if fit < best_fit - cfg.slide_fit_margin:
            break
        if all(
            abs(np.angle(np.exp(1j * (yaw - np.arctan2(S[1, 0], S[0, 0]))))) > 0.2 for S in seeds
        ):
            seeds.append(T)
    out = list(results)
    for T in seeds:
        for d in ver.weak_directions(scan, T):
            out += ver.slide(scan, T, d, _skip_below(out, cfg, margin))
    out.sort(key=lambda r: (r[1], -r[2]), reverse=True)
    return out
