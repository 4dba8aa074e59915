"""A moved object for a scanned world: a car in the world that the map does not have.

Real surveys are older than the sequences localised in them; the commonest change outdoors is
a parked car. The car (a 4.5 x 1.8 x 1.5 m box) is placed from the seed beside the route,
roughly parallel to it, 1-2.5 m from its side to the route (never on it), on real ground (the
lowest surface under its corners and centre, within 0.5 m of real points, level within
0.3 m), where no mesh vertex stands inside its footprint (grown by 0.2 m) above the ground;
it is sunk 2 cm into the lowest ground under it so that it touches it everywhere.
"""

from __future__ import annotations

import numpy as np
from scipy.spatial import cKDTree

from paloc.sim.mesh_builder import Builder
from paloc.sim.scanned.ground import Ground
from paloc.sim.scanned.route import GROUND_SUPPORT, Obstacles
from paloc.sim.scene_types import Part
from paloc.sim.walk_path import Path

CAR = (4.5, 1.8, 1.5)
GAP_RANGE = (1.0, 2.5)  # m between the car's side and the route's centre line
MIN_ROUTE_DISTANCE = 1.0  # m from the footprint to any route point
MAX_GROUND_SPREAD = 0.3
SINK = 0.02
MAX_TRIES = 200


def _footprint_distance(xy: np.ndarray, c: np.ndarray, yaw: float) -> np.ndarray:
    """Horizontal distance of points to the car's footprint rectangle (0 inside)."""
    d = xy - c
    u = d[:, 0] * np.cos(yaw) + d[:, 1] * np.sin(yaw)
    v = -d[:, 0] * np.sin(yaw) + d[:, 1] * np.cos(yaw)
    return np.hypot(np.maximum(np.abs(u) - CAR[0] / 2, 0), np.maximum(np.abs(v) - CAR[1] / 2, 0))


def place_car(
    path: Path,
    ground: Ground,
    obstacles: Obstacles,
    support: cKDTree,
    rng: np.random.Generator,
) -> tuple[Part, dict] | None:
    """The car part (world only) and its metadata, or None when no drawn spot is free."""
    route = path.xy[:: int(round(0.1 / Path.DS))]
    L, W, H = CAR
    local = np.array(
        [[u, v] for u in (-L / 2, 0.0, L / 2) for v in (-W / 2, 0.0, W / 2)], dtype=np.float64
    )
    for tries in range(1, MAX_TRIES + 1):
        s = float(rng.uniform(0.0, path.length))
        side = 1.0 if rng.random() < 0.5 else -1.0
        gap = float(rng.uniform(*GAP_RANGE))
        dyaw = float(rng.uniform(-0.15, 0.15))
        g = path.at(np.array([s]))
        h = float(g["heading"][0])
        normal = np.array([-np.sin(h), np.cos(h)]) * side
        c = np.array([g["x"][0], g["y"][0]]) + normal * (gap + W / 2)
        yaw = float(np.angle(np.exp(1j * (h + dyaw))))
        if _footprint_distance(route, c, yaw).min() < MIN_ROUTE_DISTANCE:
            continue
        R = np.array([[np.cos(yaw), -np.sin(yaw)], [np.sin(yaw), np.cos(yaw)]])
        pts = local @ R.T + c
        zg = ground(pts[:, 0], pts[:, 1])
        if not np.isfinite(zg).all() or np.ptp(zg) > MAX_GROUND_SPREAD:
            continue
        near, _ = support.query(np.column_stack([pts, zg]))
        if near.max() > GROUND_SUPPORT:
            continue
        base = float(zg.min()) - SINK
        idx = obstacles.tree.query_ball_point(c, r=float(np.hypot(L, W)) / 2 + 0.3)
        idx = np.asarray(idx, dtype=np.int64)
        inside = _footprint_distance(obstacles.tree.data[idx], c, yaw) < 0.2
        above = (obstacles.z[idx] > float(zg.max()) + 0.15) & (obstacles.z[idx] < base + H + 0.5)
        if (inside & above).any():
            continue
        b = Builder()
        part = b.box("moved:car", (c[0], c[1], base + H / 2), CAR, yaw, albedo=0.5, where="world")
        corners = part.vertices
        meta = {
            "name": "car",
            "size": list(CAR),
            "change": "added since the survey: in the world, not in the map",
            "world": {
                "xy_yaw": [float(c[0]), float(c[1]), float(yaw)],
                "bbox": [
                    [float(v) for v in corners.min(axis=0)],
                    [float(v) for v in corners.max(axis=0)],
                ],
            },
            "map": None,
            "route_distance_m": float(_footprint_distance(route, c, yaw).min()),
            "candidates_tried": tries,
        }
        return part, meta
    return None
