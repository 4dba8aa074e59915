"""The prior map of a procedural world: TLS stations placed automatically, a map of 2-6 M points.

Stations (1.5 m above the floor): a grid of one per ~10 x 10 m in every room (moved off
furniture), one on every platform deck, and one every 8-15 m along every corridor. Each scans
the *map* version of the world (``prior_map.tls_scan``: a spherical grid, 3 mm range noise) and
sees through glass with its own return probability. The points of all stations are voxel-
averaged on one world-fixed grid, accumulated station by station so memory stays bounded.

The voxel size is chosen per world so that the map lands in [2, 6] M points: a quick pilot
scan (0.6 degree steps, 0.25 m voxels) measures the surface the stations see, which sets the
voxel size for the drawn target count and the angular step (one ray per voxel at 10 m); if the
real count still falls outside the range the voxel size is corrected once and the map rebuilt.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from paloc.sim.prior_map import station_rays, tls_scan
from paloc.sim.procedural.building import Building
from paloc.sim.procedural.raycast import WorldRaycaster
from paloc.sim.scene_types import Scene

MAP_POINTS = (2_000_000, 6_000_000)
STATION_HEIGHT = 1.5
BATCH_POINTS = 8_000_000
# final voxels per pilot-estimated m^2 / resolution^2 (measured: 0.73-0.79 over seeds 0-3; the
# pilot's coarse voxels also count the edges of small things and both sides of thin ones)
PILOT_RATIO = 0.76


def place_stations(bld: Building, rng: np.random.Generator) -> list[tuple[float, float, float]]:
    out: list[tuple[float, float, float]] = []
    for fur in bld.furnished:
        r = fur.room.rect
        nx, ny = int(np.ceil(r.w / 10.0)), int(np.ceil(r.h / 10.0))
        for i in range(nx):
            for j in range(ny):
                cx, cy = r.x0 + (i + 0.5) * r.w / nx, r.y0 + (j + 0.5) * r.h / ny
                for k in range(12):
                    jit = 0.0 if k == 0 else min(2.0, 0.3 * k)
                    x = float(np.clip(cx + rng.uniform(-jit, jit), r.x0 + 0.8, r.x1 - 0.8))
                    y = float(np.clip(cy + rng.uniform(-jit, jit), r.y0 + 0.8, r.y1 - 0.8))
                    ok = bool(fur.space.clear_of_things(np.array([x]), np.array([y]), 0.5)[0])
                    if fur.platform is not None:
                        ok &= not bool(
                            fur.platform.footprint(0.5).contains(np.array([x]), np.array([y]))[0]
                        )
                    if ok:
                        out.append((x, y, STATION_HEIGHT))
                        break
        if fur.platform is not None:
            out.append(fur.platform.station())
    for c in bld.plan.corridors:
        n = max(1, int(round(c.length / rng.uniform(8.0, 15.0))))
        for i in range(n):
            x, y = c.point(c.u0 + (i + 0.5) * c.length / n)
            out.append((float(x), float(y), STATION_HEIGHT))
    return [tuple(float(np.round(v, 4)) for v in s) for s in out]


class VoxelAccumulator:
    """Centroid per voxel of a world-fixed grid, fed in batches (deterministic order)."""

    def __init__(self, lo: np.ndarray, hi: np.ndarray, resolution: float):
        self.res = float(resolution)
        self.lo = np.asarray(lo, dtype=np.float64)
        self.dims = np.ceil((np.asarray(hi) - self.lo) / self.res).astype(np.int64) + 1
        self.keys = np.zeros(0, dtype=np.int64)
        self.sums = np.zeros((0, 3))
        self.counts = np.zeros(0, dtype=np.int64)

    def _key(self, p: np.ndarray) -> np.ndarray:
        idx = np.floor((p - self.lo) / self.res).astype(np.int64)
        idx = np.clip(idx, 0, self.dims - 1)
        return (idx[:, 0] * self.dims[1] + idx[:, 1]) * self.dims[2] + idx[:, 2]

    def add(self, points: np.ndarray) -> None:
        if len(points) == 0:
            return
        keys = np.concatenate([self.keys, self._key(points)])
        w = [np.concatenate([self.sums[:, i], points[:, i]]) for i in range(3)]
        cnt = np.concatenate([self.counts, np.ones(len(points), dtype=np.int64)])
        uniq, inv = np.unique(keys, return_inverse=True)
        self.keys = uniq
        self.sums = np.stack(
            [np.bincount(inv, weights=w[i], minlength=len(uniq)) for i in range(3)], axis=1
        )
        self.counts = np.bincount(inv, weights=cnt, minlength=len(uniq)).astype(np.int64)

    def points(self) -> np.ndarray:
        return self.sums / self.counts[:, None]


def _scan(
    rc: WorldRaycaster,
    stations: list,
    step: float,
    sigma: float,
    seed: int,
    acc: VoxelAccumulator,
    progress: Callable[[int, int], None] | None,
    offset: int = 0,
    total: int | None = None,
) -> int:
    """Scan every station into ``acc``; returns the number of raw points."""
    raw, batch, n = 0, [], 0
    for k, st in enumerate(stations):
        rc.prefix = (offset + k,)
        pts = tls_scan(rc, [st], step, sigma, int(seed) * 4096 + offset + k)
        raw += len(pts)
        batch.append(pts)
        n += len(pts)
        if n >= BATCH_POINTS:
            acc.add(np.vstack(batch))
            batch, n = [], 0
        if progress is not None:
            progress(k + 1, total or len(stations))
    if batch:
        acc.add(np.vstack(batch))
    return raw


def build_map(
    bld: Building,
    scene: Scene,
    stations: list,
    sigma: float,
    seed: int,
    glass_return: float,
    target: int,
    resolution: float | None = None,
    step_deg: float | None = None,
    progress: Callable[[int, int], None] | None = None,
) -> tuple[np.ndarray, dict]:
    """The map points (N, 3) and how they were made (voxel, step, counts; no timings, so
    the metadata stays identical for a seed)."""
    rc = WorldRaycaster(scene, "map", glass_return, seed, stream=8)
    b = bld.plan.bounds().grow(6.0)
    top = max(h for _, h in bld.free_volumes()) + 1.0
    lo, hi = np.array([b.x0, b.y0, -1.0]), np.array([b.x1, b.y1, top])
    info: dict = {"target_points": int(target), "stations": len(stations)}
    calibrate = resolution is None
    if resolution is None:
        pilot = VoxelAccumulator(lo, hi, 0.25)
        _scan(rc, stations, 0.6, 0.0, seed, pilot, None, offset=10_000)
        seen = len(pilot.keys) * 0.25**2  # m^2 of surface the stations see
        resolution = float(np.round(np.sqrt(PILOT_RATIO * seen / target), 4))
        info["seen_area_m2"] = round(float(seen), 1)
    for attempt in range(2):
        step = step_deg or float(np.clip(np.round(np.rad2deg(resolution / 10.0), 3), 0.05, 1.0))
        acc = VoxelAccumulator(lo, hi, resolution)
        raw = _scan(rc, stations, step, sigma, seed, acc, progress)
        n = len(acc.keys)
        info.update(
            {
                "resolution": resolution,
                "tls_step_deg": step,
                "raw_points": int(raw),
                "points": int(n),
                "rays_per_station": int(len(station_rays(step))),
            }
        )
        if not calibrate or MAP_POINTS[0] <= n <= MAP_POINTS[1] or attempt == 1:
            break
        resolution = float(np.round(resolution * np.sqrt(n / target), 4))
    return acc.points(), info
