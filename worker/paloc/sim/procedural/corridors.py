"""Corridor side features (doors, niches, pipes, lamps, radiators, cabinets) outside the
featureless stretches.

A featureless stretch is left exactly plain: planar floor, walls and ceiling, nothing on them
(and no map change there), so a LiDAR inside it sees only surfaces whose normals are
perpendicular to the corridor axis except what lies beyond the stretch's ends. Everywhere else
features are drawn along both walls (wall-mounted ones protrude <= 0.12 m; pipes run under the
ceiling, <= 0.55 m from a wall).
"""

from __future__ import annotations

import numpy as np

from paloc.sim.mesh_builder import Builder
from paloc.sim.procedural.geometry import Rect, subtract
from paloc.sim.procedural.plan import Corridor
from paloc.sim.procedural.shell import SLAB, WALL, Hole, side_box

END_MARGIN = 0.8  # m kept plain at a corridor's ends (junction headers, dead-end walls)


def featured_intervals(corr: Corridor) -> list[tuple[float, float]]:
    """u intervals of the corridor where side features may go."""
    plain = [(a - 0.3, b + 0.3) for a, b in corr.featureless]
    return [
        (a, b)
        for a, b in subtract(corr.u0 + END_MARGIN, corr.u1 - END_MARGIN, plain)
        if b - a > 1.0
    ]


def _box(b: Builder, name: str, r: Rect, z0: float, z1: float, albedo: float) -> None:
    b.aabb(name, (r.x0, r.y0, z0), (r.x1, r.y1, z1), albedo)


def corridor_features(
    b: Builder, corr: Corridor, rng: np.random.Generator
) -> tuple[dict[str, list[Hole]], dict[str, int]]:
    """Add the corridor's features to ``b``; returns the wall holes per side and counts."""
    rect = corr.rect
    name = f"corridor{corr.id}"
    H = corr.height
    holes: dict[str, list[Hole]] = {}
    counts = {"doors": 0, "niches": 0, "pipes": 0, "lamps": 0, "wall_boxes": 0}
    long_sides = ("s", "n") if corr.axis == "x" else ("w", "e")
    spans = featured_intervals(corr)

    def inward(side: str, p: float, q: float, d0: float, d1: float) -> Rect:
        """Plan box *inside* the corridor along ``side``, d0..d1 from the wall line."""
        return side_box(rect, side, p, q, -d1, -d0)

    for side in long_sides:
        side_holes: list[Hole] = []
        for a, c in spans:
            u = a + rng.uniform(0.3, 2.5)
            while True:
                kind = rng.choice(["door", "door", "niche", "radiator", "cabinet", "none"])
                w = {"door": rng.uniform(0.9, 1.2), "niche": rng.uniform(0.8, 2.0)}.get(
                    str(kind), rng.uniform(0.5, 1.6)
                )
                if u + w > c:
                    break
                p, q = u, u + w
                if kind == "door":
                    h = min(rng.uniform(2.0, 2.15), H - 0.15)
                    side_holes.append(Hole(p, q, -SLAB, h, "door"))
                    depth = 0.08
                    panel = float(rng.choice([0.03, rng.uniform(0.25, 0.75)], p=[0.15, 0.85]))
                    _box(
                        b,
                        f"{name}/door",
                        side_box(rect, side, p, q, depth, WALL + 0.05),
                        -SLAB,
                        h,
                        panel,
                    )
                    _box(
                        b,
                        f"{name}/door_sill",
                        side_box(rect, side, p, q, 0.0, depth),
                        -SLAB,
                        0.0,
                        0.4,
                    )
                    fr = 0.06
                    for fp, fq in ((p - fr, p), (q, q + fr)):
                        _box(
                            b,
                            f"{name}/door_frame",
                            inward(side, fp, fq, 0.0, 0.03),
                            0.0,
                            h + fr,
                            0.8,
                        )
                    _box(
                        b,
                        f"{name}/door_frame",
                        inward(side, p - fr, q + fr, 0.0, 0.03),
                        h,
                        h + fr,
                        0.8,
                    )
                    hu = q - 0.12 if rng.random() < 0.5 else p + 0.02
                    _box(
                        b,
                        f"{name}/door_handle",
                        side_box(rect, side, hu, hu + 0.1, 0.02, depth),
                        0.98,
                        1.03,
                        0.9,
                    )
                    counts["doors"] += 1
                elif kind == "niche":
                    z0 = rng.uniform(0.6, 1.0)
                    z1 = min(z0 + rng.uniform(0.5, 1.2), H - 0.3)
                    side_holes.append(Hole(p, q, z0, z1, "niche"))
                    _box(
                        b,
                        f"{name}/niche_back",
                        side_box(rect, side, p, q, 0.15, WALL + 0.05),
                        z0,
                        z1,
                        rng.uniform(0.4, 0.8),
                    )
                    counts["niches"] += 1
                elif kind == "radiator":
                    _box(b, f"{name}/radiator", inward(side, p, q, 0.0, 0.1), 0.15, 0.65, 0.8)
                    counts["wall_boxes"] += 1
                elif kind == "cabinet":
                    z0 = rng.uniform(0.9, 1.3)
                    _box(
                        b,
                        f"{name}/wall_cabinet",
                        inward(side, p, min(q, p + 0.6), 0.0, 0.12),
                        z0,
                        z0 + rng.uniform(0.4, 0.8),
                        rng.uniform(0.3, 0.9),
                    )
                    counts["wall_boxes"] += 1
                u = q + rng.uniform(1.0, 6.0)
        holes[side] = side_holes

    for a, c in spans:
        # lamps on the ceiling, pipes along one wall under the ceiling
        if rng.random() < 0.8:
            step = rng.uniform(2.5, 5.0)
            for u in np.arange(a + step / 2, c - 0.6, step):
                lamp = corr.stretch_rect(u - 0.6, u + 0.6)
                cx = (lamp.x0 + lamp.x1) / 2 if corr.axis == "y" else None
                cy = (lamp.y0 + lamp.y1) / 2 if corr.axis == "x" else None
                if corr.axis == "x":
                    r = Rect(lamp.x0, cy - 0.1, lamp.x1, cy + 0.1)
                else:
                    r = Rect(cx - 0.1, lamp.y0, cx + 0.1, lamp.y1)
                _box(b, f"{name}/lamp", r, H - 0.06, H, 0.9)
                counts["lamps"] += 1
        if rng.random() < 0.6 and c - a > 2.0:
            side = long_sides[int(rng.integers(2))]
            for k in range(int(rng.integers(1, 4))):
                sz = rng.uniform(0.06, 0.14)
                d0 = 0.05 + k * 0.18
                z1 = H - 0.05 - rng.uniform(0.0, 0.1)
                _box(
                    b,
                    f"{name}/pipe",
                    inward(side, a, c, d0, d0 + sz),
                    z1 - sz,
                    z1,
                    rng.uniform(0.3, 0.9),
                )
                counts["pipes"] += 1
    return holes, counts
