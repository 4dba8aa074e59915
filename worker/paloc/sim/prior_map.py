"""Prior map as a terrestrial laser scan (TLS) of the *map* version of a scene.

Each station casts a dense spherical grid of rays (full turn in azimuth, -60..+90 deg in
elevation, ``step_deg`` apart) from a static tripod position, with Gaussian range noise
(``sigma``, ~3 mm like an RTC360/BLK360), a 0.5..130 m range and no returns at grazing
incidence. The union of the stations is voxel-downsampled (centroid per voxel) to
``resolution``. So the map has the occlusion holes real TLS maps have (behind furniture, under
tables, far side of pillars), and the moved object sits where it was at survey time.

It is written with ``paloc.io.point_clouds`` (binary PCD and PLY).
"""

from __future__ import annotations

from collections.abc import Callable
from functools import lru_cache

import numpy as np

from paloc.sim.raycaster import Raycaster
from paloc.sim.scene_types import Scene

TLS_MIN_RANGE = 0.5
TLS_MAX_RANGE = 130.0
TLS_ELEVATION_DEG = (-60.0, 90.0)
MAX_RAYS_PER_CAST = 2_000_000


def station_rays(step_deg: float) -> np.ndarray:
    """Unit directions of one station's spherical grid."""
    az = np.deg2rad(np.arange(0.0, 360.0, step_deg))
    el = np.deg2rad(np.arange(TLS_ELEVATION_DEG[0], TLS_ELEVATION_DEG[1] + 1e-9, step_deg))
    A, E = np.meshgrid(az, el, indexing="xy")
    ce = np.cos(E)
    return np.stack([ce * np.cos(A), ce * np.sin(A), np.sin(E)], axis=-1).reshape(-1, 3)


def tls_scan(
    raycaster: Raycaster,
    stations: list[tuple[float, float, float]],
    step_deg: float,
    sigma: float,
    seed: int,
    progress: Callable[[int, int], None] | None = None,
) -> np.ndarray:
    """Raw TLS points (N, 3) float64 of all stations."""
    dirs = station_rays(step_deg)
    out = []
    n_chunks = int(np.ceil(len(dirs) / MAX_RAYS_PER_CAST))
    total = len(stations) * n_chunks
    done = 0
    for si, st in enumerate(stations):
        rng = np.random.default_rng([int(seed), 3, si])
        origin = np.asarray(st, dtype=np.float64)
        for c in range(n_chunks):
            d = dirs[c * MAX_RAYS_PER_CAST : (c + 1) * MAX_RAYS_PER_CAST]
            if getattr(raycaster, "keyed", False):  # random effects seeded per station/chunk
                hit = raycaster.cast(np.broadcast_to(origin, d.shape), d, key=(si, c))
            else:
                hit = raycaster.cast(np.broadcast_to(origin, d.shape), d)
            r = hit["t_hit"]
            cos_inc = np.abs(np.einsum("ij,ij->i", hit["normal"], d))
            ok = np.isfinite(r) & (r >= TLS_MIN_RANGE) & (r <= TLS_MAX_RANGE) & (cos_inc > 0.02)
            r = r[ok]
            if sigma > 0:
                r = r + rng.normal(0.0, sigma, size=r.shape)
            out.append(origin + d[ok] * r[:, None])
            done += 1
            if progress is not None:
                progress(done, total)
    return np.vstack(out) if out else np.zeros((0, 3))


def voxel_downsample(points: np.ndarray, resolution: float) -> np.ndarray:
    """Centroid of the points in each voxel, voxels in lexicographic order (deterministic)."""
    if len(points) == 0 or resolution <= 0:
        return np.asarray(points, dtype=np.float64)
    idx = np.floor(points / resolution).astype(np.int64)
    idx -= idx.min(axis=0)
    dims = idx.max(axis=0) + 1
    key = (idx[:, 0] * dims[1] + idx[:, 1]) * dims[2] + idx[:, 2]
    uniq, inv, counts = np.unique(key, return_inverse=True, return_counts=True)
    out = np.empty((len(uniq), 3))
    for i in range(3):
        out[:, i] = np.bincount(inv, weights=points[:, i], minlength=len(uniq)) / counts
    return out


def build_prior_map(
    scene: Scene,
    resolution: float,
    sigma: float,
    seed: int,
    step_deg: float | None = None,
    progress: Callable[[int, int], None] | None = None,
) -> np.ndarray:
    """The map (N, 3) float64, world frame."""
    rc = scene.raycaster("map")
    raw = tls_scan(rc, scene.tls_stations, step_deg or scene.tls_step_deg, sigma, seed, progress)
    return voxel_downsample(raw, resolution)


@lru_cache(maxsize=4)
def cached_prior_map(
    scene_name: str, resolution: float, sigma: float, seed: int, step_deg: float | None
) -> np.ndarray:
    """``build_prior_map`` of a named scene, memoised in-process (read-only result): test
    suites that simulate many sequences of one scene and seed build its map once."""
    from paloc.sim.scenes import build_scene

    pts = build_prior_map(build_scene(scene_name), resolution, sigma, seed, step_deg)
    pts.setflags(write=False)
    return pts
