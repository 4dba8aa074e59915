"""The measurements that decide whether a pose of the first scan is right in the prior map.

The automatic search, a given initial pose and relocalisation all refine a pose by
coarse-to-fine point-to-plane ICP and then ask the same questions of it: what share of the
scan fits the map, along which directions the scan's geometry is weak, whether a shifted pose
is pulled back, and where along a weak direction the scan fits. ``Verifier`` answers them for
one map and configuration, with occupancy pre-filters so that the KD-tree is only asked about
points that can have a map point within the gate; ``verifier`` keeps one per map.
"""

from __future__ import annotations

from typing import TypeAlias

import numpy as np
import small_gicp

from paloc.core.arrays import FloatArray
from paloc.engine.config import InitConfig, MapFactorConfig
from paloc.engine.map_factor import MapMatcher
from paloc.engine.map_occupancy import Occupancy
from paloc.engine.prior_map import PriorMap

# The refinement's structure (its tuning values are in ``InitConfig``): refinement stages
# (gate m, scan resolution), the occupancy grids shared by the gates, and the tolerance of the
# fitness bound before refinement stages 2 and 3.
REFINE_STAGES = ((2.0, "coarse"), (0.8, "coarse"), (0.3, "fine"))
OCCUPANCY_VOXELS = (0.5, 1.0, 2.0)
PRUNE_TOL = (2.0, 1.0)

Fit: TypeAlias = tuple[FloatArray, float, float]  # a refined pose: (T, fitness, rmse)


def verifier(prior: PriorMap, cfg: InitConfig, threads: int) -> Verifier:
    """The map's verifier for this configuration, built once: its occupancy grids and coarse
    map cost a second on a large map, and relocalisation asks for them again and again."""
    key = (cfg.model_dump_json(), threads)
    cache: dict[tuple[str, int], Verifier] = prior.caches.setdefault("verifier", {})
    if key not in cache:
        cache[key] = Verifier(prior, cfg, threads)
    return cache[key]


class SearchScan:
    """The first scan at the resolutions the search uses, computed once."""

    def __init__(self, scan_body: FloatArray, cfg: InitConfig):
        self.full = np.ascontiguousarray(scan_body, dtype=np.float64)
        self.coarse = _downsample(self.full, cfg.coarse_voxel)
        self.fine = _downsample(self.full, cfg.coarse_voxel / 2.5)


class Verifier:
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

    def _near(self, pts: FloatArray, T: FloatArray, tol: float) -> FloatArray:
        near = self.occupancy(tol).hits(pts @ T[:3, :3].T + T[:3, 3])
        return pts[near] if near.sum() >= 20 else pts

    def register(self, pts: FloatArray, T: FloatArray, gate: float) -> FloatArray:
        """The map factor's Gauss-Newton at one gate; wide gates on the coarse map."""
        mcfg = MapFactorConfig(
            max_correspondence=gate,
            fine_correspondence=None,
            point_kernel=gate / 2,
            max_iterations=6,
        )
        prior = self.coarse_map() if gate > 2 * self.cfg.fit_gate else self.prior
        # points beyond about half the gate rarely pull and are the slow KD-tree queries
        T_reg: FloatArray = MapMatcher(prior, mcfg, self.threads).register(
            self._near(pts, T, gate / 2), T
        )[0]
        return T_reg

    def refine(self, scan: SearchScan, T: FloatArray, skip_below: float = 0.0) -> Fit:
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

    def fit(self, pts: FloatArray, T: FloatArray) -> tuple[float, float]:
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

    def _translation_information(
        self, scan: SearchScan, T: FloatArray
    ) -> tuple[FloatArray, FloatArray] | None:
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

    def weak_directions(self, scan: SearchScan, T: FloatArray) -> list[FloatArray]:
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

    def free_directions(self, scan: SearchScan, T: FloatArray) -> list[tuple[str, FloatArray]]:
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

    def unpulled_axes(self, scan: SearchScan, T: FloatArray) -> str:
        """Body axes (x, y, z) along which the scan cannot fix the position."""
        return "".join(sorted({axis for axis, _ in self.free_directions(scan, T)}))

    def slide(
        self, scan: SearchScan, T: FloatArray, d: FloatArray, skip_below: float = 0.0
    ) -> list[Fit]:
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
        out: list[Fit] = []
        for i in picks:
            T_s = T.copy()
            T_s[:3, 3] += offsets[i] * d
            out.append(self.refine(scan, T_s, skip_below))
        return out


def refine(
    prior: PriorMap,
    scan_body: FloatArray,
    T: FloatArray,
    cfg: InitConfig,
    threads: int,
) -> Fit:
    """Coarse-to-fine refinement of one pose; returns (T, fitness, rmse)."""
    return verifier(prior, cfg, threads).refine(SearchScan(scan_body, cfg), np.asarray(T, float))


def degenerate_axes(
    prior: PriorMap, scan_body: FloatArray, T: FloatArray, cfg: InitConfig | None = None
) -> str:
    """Translation axes along which this scan cannot fix the pose in the map."""
    cfg = cfg or InitConfig()
    return verifier(prior, cfg, prior.threads).unpulled_axes(SearchScan(scan_body, cfg), T)


def _downsample(points: FloatArray, voxel: float) -> FloatArray:
    cloud = small_gicp.voxelgrid_sampling(np.ascontiguousarray(points, np.float64), voxel)
    return np.asarray(cloud.points())[:, :3]
