"""Corridor side features (doors, niches, pipes, lamps, radiators, cabinets) outside the
featureless stretches.

A featureless stretch is left exactly plain: planar floor, walls and ceiling, nothing on them
(and no map change there), so a LiDAR inside it sees only surfaces whose normals are
perpendicular to the corridor axis except what lies beyond the stretch's ends. Everywhere else
features are drawn along both walls (wall-mounted ones protrude <= 0.12 m; pipes run under the
ceiling, <= 0.55 m from a wall).
"""

from __future__ import annotations

from dataclasses import dataclass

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


@dataclass(frozen=True)
class _Wall:
    """One long side of a corridor, where its side features are built."""

    b: Builder
    corr: Corridor
    side: str

    @property
    def height(self) -> float:
        return self.corr.height

    def box(self, what: str, r: Rect, z0: float, z1: float, albedo: float) -> None:
        _box(self.b, f"corridor{self.corr.id}/{what}", r, z0, z1, albedo)

    def outward(self, p: float, q: float, d0: float, d1: float) -> Rect:
        """Plan box in (or behind) the wall, d0..d1 out from the wall line."""
        return side_box(self.corr.rect, self.side, p, q, d0, d1)

    def inward(self, p: float, q: float, d0: float, d1: float) -> Rect:
        """Plan box *inside* the corridor, d0..d1 from the wall line."""
        return side_box(self.corr.rect, self.side, p, q, -d1, -d0)


def _door(wall: _Wall, p: float, q: float, rng: np.random.Generator) -> Hole:
    """A door in the wall: the panel set back in the opening, a sill, a frame, a handle."""
    h = min(rng.uniform(2.0, 2.15), wall.height - 0.15)
    depth = 0.08
    panel = float(rng.choice([0.03, rng.uniform(0.25, 0.75)], p=[0.15, 0.85]))
    wall.box("door", wall.outward(p, q, depth, WALL + 0.05), -SLAB, h, panel)
    wall.box("door_sill", wall.outward(p, q, 0.0, depth), -SLAB, 0.0, 0.4)
    fr = 0.06
    for fp, fq in ((p - fr, p), (q, q + fr)):
        wall.box("door_frame", wall.inward(fp, fq, 0.0, 0.03), 0.0, h + fr, 0.8)
    wall.box("door_frame", wall.inward(p - fr, q + fr, 0.0, 0.03), h, h + fr, 0.8)
    hu = q - 0.12 if rng.random() < 0.5 else p + 0.02
    wall.box("door_handle", wall.outward(hu, hu + 0.1, 0.02, depth), 0.98, 1.03, 0.9)
    return Hole(p, q, -SLAB, h, "door")


def _niche(wall: _Wall, p: float, q: float, rng: np.random.Generator) -> Hole:
    """A recess in the wall with a back panel."""
    z0 = rng.uniform(0.6, 1.0)
    z1 = min(z0 + rng.uniform(0.5, 1.2), wall.height - 0.3)
    wall.box("niche_back", wall.outward(p, q, 0.15, WALL + 0.05), z0, z1, rng.uniform(0.4, 0.8))
    return Hole(p, q, z0, z1, "niche")


def _radiator(wall: _Wall, p: float, q: float, rng: np.random.Generator) -> None:
    wall.box("radiator", wall.inward(p, q, 0.0, 0.1), 0.15, 0.65, 0.8)


def _cabinet(wall: _Wall, p: float, q: float, rng: np.random.Generator) -> None:
    """A wall-mounted cabinet, at most 0.6 m wide."""
    z0 = rng.uniform(0.9, 1.3)
    wall.box(
        "wall_cabinet",
        wall.inward(p, min(q, p + 0.6), 0.0, 0.12),
        z0,
        z0 + rng.uniform(0.4, 0.8),
        rng.uniform(0.3, 0.9),
    )


# kind -> how it is built and what it counts as ("none" leaves the wall plain)
_SIDE_FEATURES = {
    "door": (_door, "doors"),
    "niche": (_niche, "niches"),
    "radiator": (_radiator, "wall_boxes"),
    "cabinet": (_cabinet, "wall_boxes"),
}


def _side_features(
    wall: _Wall, spans: list[tuple[float, float]], rng: np.random.Generator, counts: dict
) -> list[Hole]:
    """Features one after another along the wall within each span; returns the wall's holes."""
    holes: list[Hole] = []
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
            if str(kind) in _SIDE_FEATURES:
                build, counted = _SIDE_FEATURES[str(kind)]
                hole = build(wall, p, q, rng)
                if hole is not None:
                    holes.append(hole)
                counts[counted] += 1
            u = q + rng.uniform(1.0, 6.0)
    return holes


def _lamps(b: Builder, corr: Corridor, a: float, c: float, rng: np.random.Generator) -> int:
    """Strip lamps on the ceiling's centre line along [a, c] (sometimes none); returns how many."""
    if rng.random() >= 0.8:
        return 0
    n = 0
    step = rng.uniform(2.5, 5.0)
    for u in np.arange(a + step / 2, c - 0.6, step):
        lamp = corr.stretch_rect(u - 0.6, u + 0.6)
        cx = (lamp.x0 + lamp.x1) / 2 if corr.axis == "y" else None
        cy = (lamp.y0 + lamp.y1) / 2 if corr.axis == "x" else None
        if corr.axis == "x":
            r = Rect(lamp.x0, cy - 0.1, lamp.x1, cy + 0.1)
        else:
            r = Rect(cx - 0.1, lamp.y0, cx + 0.1, lamp.y1)
        _box(b, f"corridor{corr.id}/lamp", r, corr.height - 0.06, corr.height, 0.9)
        n += 1
    return n


def _pipes(
    b: Builder, corr: Corridor, a: float, c: float, rng: np.random.Generator, sides: tuple
) -> int:
    """1-3 pipes under the ceiling along one wall over [a, c] (sometimes none); returns how many."""
    if not (rng.random() < 0.6 and c - a > 2.0):
        return 0
    wall = _Wall(b, corr, sides[int(rng.integers(2))])
    n = int(rng.integers(1, 4))
    for k in range(n):
        sz = rng.uniform(0.06, 0.14)
        d0 = 0.05 + k * 0.18
        z1 = corr.height - 0.05 - rng.uniform(0.0, 0.1)
        wall.box("pipe", wall.inward(a, c, d0, d0 + sz), z1 - sz, z1, rng.uniform(0.3, 0.9))
    return n


def corridor_features(
    b: Builder, corr: Corridor, rng: np.random.Generator
) -> tuple[dict[str, list[Hole]], dict[str, int]]:
    """Add the corridor's features to ``b``; returns the wall holes per side and counts."""
    counts = {"doors": 0, "niches": 0, "pipes": 0, "lamps": 0, "wall_boxes": 0}
    long_sides = ("s", "n") if corr.axis == "x" else ("w", "e")
    spans = featured_intervals(corr)
    holes = {side: _side_features(_Wall(b, corr, side), spans, rng, counts) for side in long_sides}
    for a, c in spans:  # lamps on the ceiling, pipes along one wall under the ceiling
        counts["lamps"] += _lamps(b, corr, a, c, rng)
        counts["pipes"] += _pipes(b, corr, a, c, rng, long_sides)
    return holes, counts
