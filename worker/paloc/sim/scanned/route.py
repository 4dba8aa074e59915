"""The walk of a scanned world: a closed loop in the free space around the scanner.

Real data is dense and complete only near where it was taken, so the loop goes round the
scanner: a circle or a rounded rectangle, 2-8 m in radius (half-size), centred within 3 m of
``scan_origin``, its size, shape, orientation and direction drawn from the seed. A candidate is
kept when, every 0.1 m along the smoothed loop, there is ground under it (the lowest mesh
surface, within 0.5 m of a real point, so not a Poisson extrapolation, and changing by at most
0.2 m from one sample to the next) and no mesh vertex within 0.5 m horizontally between
0.25 m above that ground (what is lower is stepped over) and the top of the body (the carrier
height + 0.5 m, at least 1.9 m). Candidates are drawn until one is clear: each is first
screened against a raster of the free space (``free_space``), and a survivor is checked
exactly on the loop the motion will follow.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial import cKDTree

from paloc.errors import ConfigError
from paloc.sim.scanned.free_space import FreeSpace
from paloc.sim.scanned.ground import Ground
from paloc.sim.walk_path import Path, PathSpec

RADIUS_RANGE = (2.0, 8.0)  # m, circle radius / rectangle half-size
CENTRE_OFFSET = 3.0  # m, largest distance of the loop's centre from the scanner
CLEARANCE = 0.5  # m, horizontal, from any mesh vertex in the body's height band
BAND_BOTTOM = 0.25  # m above the ground
HEAD_ROOM = 0.5  # m above the carrier
MIN_BODY_TOP = 1.9  # m above the ground: a person carrying the rig
GROUND_SUPPORT = 0.5  # m, ground under the loop at most this far from a real point
MAX_STEP = 0.2  # m, ground height change between samples
SAMPLE = 0.1  # m along the loop
MAX_TRIES = 10_000  # drawn loops screened against the raster (~0.2 ms each)
SCREEN_MARGIN = 0.1  # m more clearance on the raster: the drawn outline is not yet smoothed
CIRCLE_WAYPOINTS = 24


@dataclass
class Loop:
    spec: PathSpec
    info: dict  # what was drawn and measured (metadata.world.route)


class Obstacles:
    """Mesh vertices and triangle centroids near the scanner, for the clearance test."""

    def __init__(self, vertices: np.ndarray, triangles: np.ndarray, centre: np.ndarray):
        pts = np.vstack([vertices, vertices[triangles].mean(axis=1)])
        reach = RADIUS_RANGE[1] + CENTRE_OFFSET + 2.0
        near = np.hypot(pts[:, 0] - centre[0], pts[:, 1] - centre[1]) <= reach
        self.xyz = pts[near]
        self.z = pts[near, 2]
        self.tree = cKDTree(pts[near, :2])

    def blocked(self, xy: np.ndarray, zg: np.ndarray, top: float, radius: float) -> np.ndarray:
        """Per sample: horizontal distance to the nearest vertex in the body's band within
        ``radius`` (inf when there is none)."""
        lists = self.tree.query_ball_point(xy, r=radius)
        counts = np.fromiter((len(v) for v in lists), dtype=np.int64, count=len(lists))
        if counts.sum() == 0:
            return np.full(len(xy), np.inf)
        idx = np.concatenate([np.asarray(v, dtype=np.int64) for v in lists])
        sample = np.repeat(np.arange(len(xy)), counts)
        rel = self.z[idx] - zg[sample]
        inband = (rel > BAND_BOTTOM) & (rel < top)
        d = np.hypot(*(self.tree.data[idx[inband]] - xy[sample[inband]]).T)
        out = np.full(len(xy), np.inf)
        np.minimum.at(out, sample[inband], d)
        return out


def outline(a: float, b: float, r: float, yaw: float, centre: np.ndarray) -> np.ndarray:
    """Points every ~SAMPLE m on a rounded rectangle of half-sizes a, b and corner radius r
    (a circle when r = a = b): the drawn loop before it is smoothed."""
    corners = np.array([[1, 1], [-1, 1], [-1, -1], [1, -1]], dtype=np.float64)
    out = []
    for k, (sx, sy) in enumerate(corners):
        c = np.array([sx * (a - r), sy * (b - r)])
        th = np.pi / 2 * k + np.linspace(0, np.pi / 2, max(2, int(np.pi / 2 * r / SAMPLE)))
        out.append(c + r * np.stack([np.cos(th), np.sin(th)], axis=1))
        nxt = corners[(k + 1) % 4] * [a - r, b - r]
        end = c + r * np.array([np.cos(th[-1]), np.sin(th[-1])])
        start = nxt + r * np.array([np.cos(th[-1]), np.sin(th[-1])])
        n = int(np.linalg.norm(start - end) / SAMPLE)
        if n > 1:
            out.append(end + (start - end) * np.linspace(0, 1, n + 1)[1:-1, None])
    local = np.vstack(out)
    R = np.array([[np.cos(yaw), -np.sin(yaw)], [np.sin(yaw), np.cos(yaw)]])
    return local @ R.T + centre


def _candidate(rng: np.random.Generator, centre: np.ndarray) -> tuple[np.ndarray, float, dict]:
    """Waypoints, corner radius and description of one drawn loop (a fixed order of draws)."""
    circle = bool(rng.random() < 0.5)
    a = float(rng.uniform(*RADIUS_RANGE))
    b = float(rng.uniform(RADIUS_RANGE[0], a))
    yaw = float(rng.uniform(0.0, np.pi))
    corner = float(rng.uniform(1.0, 0.9 * b))
    dist = CENTRE_OFFSET * float(np.sqrt(rng.random()))
    ang = float(rng.uniform(-np.pi, np.pi))
    reverse = bool(rng.random() < 0.5)
    anchor_u = float(rng.random())
    c = centre + dist * np.array([np.cos(ang), np.sin(ang)])
    if circle:
        th = np.linspace(0.0, 2 * np.pi, CIRCLE_WAYPOINTS, endpoint=False)
        local = a * np.stack([np.cos(th), np.sin(th)], axis=1)
        corner, b = a, a
    else:
        local = np.array([[-a, -b], [a, -b], [a, b], [-a, b]])
    R = np.array([[np.cos(yaw), -np.sin(yaw)], [np.sin(yaw), np.cos(yaw)]])
    wp = local @ R.T + c
    if reverse:
        wp = wp[::-1].copy()
    info = {
        "shape": "circle" if circle else "rounded_rectangle",
        "centre": [float(v) for v in c],
        "half_size": [a, b],
        "yaw_deg": float(np.rad2deg(yaw)),
        "corner_radius": corner,
        "direction": "clockwise" if reverse else "counter-clockwise",
        "anchor_fraction": anchor_u,
    }
    return wp, corner, info


def _finite(v: float) -> float | None:
    return float(v) if np.isfinite(v) else None


def plan_loop(
    ground: Ground,
    obstacles: Obstacles,
    support: cKDTree,
    scan_origin: np.ndarray,
    carrier_height: float,
    rng: np.random.Generator,
) -> Loop:
    """The first drawn loop that passes every test; ConfigError when none of MAX_TRIES does."""
    top = max(MIN_BODY_TOP, carrier_height + HEAD_ROOM)
    step = int(round(SAMPLE / Path.DS))
    centre = np.asarray(scan_origin[:2], dtype=np.float64)
    reach = RADIUS_RANGE[1] + CENTRE_OFFSET + CLEARANCE + SCREEN_MARGIN + 0.5
    free = FreeSpace(
        ground, obstacles.xyz, support, centre, reach, (BAND_BOTTOM, top), GROUND_SUPPORT, MAX_STEP
    )
    refused = {"screened": 0, "no_ground": 0, "ground_not_real": 0, "ground_step": 0, "blocked": 0}
    for tries in range(1, MAX_TRIES + 1 if free.area(CLEARANCE) > 0 else 1):
        wp, corner, info = _candidate(rng, centre)
        a, b = info["half_size"]
        drawn = outline(a, b, corner, np.deg2rad(info["yaw_deg"]), np.asarray(info["centre"]))
        if not free.clear(drawn, CLEARANCE + SCREEN_MARGIN):
            refused["screened"] += 1
            continue
        shape = Path(PathSpec(wp, tuple(wp[0]), corner_radius=corner))
        xy = shape.xy[::step]
        zg = ground(xy[:, 0], xy[:, 1])
        if not np.isfinite(zg).all():
            refused["no_ground"] += 1
            continue
        gap, _ = support.query(np.column_stack([xy, zg]))
        if gap.max() > GROUND_SUPPORT:
            refused["ground_not_real"] += 1
            continue
        if np.abs(np.diff(np.append(zg, zg[0]))).max() > MAX_STEP:
            refused["ground_step"] += 1
            continue
        if np.isfinite(obstacles.blocked(xy, zg, top, CLEARANCE)).any():
            refused["blocked"] += 1
            continue
        anchor = shape.xy[int(info.pop("anchor_fraction") * len(shape.xy)) % len(shape.xy)]
        clearance = obstacles.blocked(xy, zg, top, 3.0)
        spec = PathSpec(
            wp, (float(anchor[0]), float(anchor[1])), ground=ground, corner_radius=corner
        )
        info.update(
            {
                "length": shape.length,
                "anchor": [float(v) for v in anchor],
                "min_clearance_m": _finite(clearance.min()),  # None: nothing within 3 m
                "clearance_rule": f">= {CLEARANCE} m horizontally from mesh vertices "
                f"{BAND_BOTTOM}-{top:.2f} m above the ground",
                "ground_z_range": [float(zg.min()), float(zg.max())],
                "ground_max_gap_to_real_points_m": float(gap.max()),
                "candidates_tried": tries,
                "candidates_refused": refused,
            }
        )
        return Loop(spec, info)
    raise ConfigError(
        "scan_map",
        f"no closed loop of {RADIUS_RANGE[0]:g}-{RADIUS_RANGE[1]:g} m around scan_origin "
        f"{tuple(float(v) for v in scan_origin)} keeps {CLEARANCE} m clear of the mesh over real "
        f"ground ({sum(refused.values())} drawn: "
        f"{', '.join(f'{k} {v}' for k, v in refused.items())}; "
        f"{free.area(CLEARANCE):.0f} m2 free within {reach:.0f} m)",
    )
