"""Furnishing a room: its hub and walkways, a platform, clutter, or a car park's pillars and cars.

Each room gets a *hub* (a point >= 2 m from the walls) and an L-shaped walkway from every
opening to it (straight in, perpendicular to the wall, then along to the hub); a room with a
platform also gets a walkway from the hub to the foot of its ramp or stairs. Walkways are kept
1 m clear on each side (the hub 1.6 m), and so are the areas in front of openings and around the
platform; the route only ever follows walkways, which is what keeps it clear of the clutter.
Clutter (tables, shelves, cabinets, box stacks, crates, pillars, opaque and glass partitions,
black wall panels, chairs) is drawn per room at a random density and placed by rejection
sampling in the remaining space. A car park instead gets a regular grid of identical pillars and
identical cars parked along the pillar lines, its walkways running half-way between them.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from paloc.sim.procedural.geometry import Rect, WallFrame, segment_rect
from paloc.sim.procedural.plan import Door, Room
from paloc.sim.procedural.platforms import APPROACH, PlacedPlatform, door_zone, place_platform
from paloc.sim.procedural.things import Thing, car_model, draw_thing

WALK_HALF = 1.0  # m kept clear on each side of a walkway
HUB_HALF = 1.6
HUB_MARGIN = 2.0

CLUTTER_KINDS = (
    ("table", 0.16),
    ("shelf", 0.14),
    ("cabinet", 0.12),
    ("boxes", 0.14),
    ("crate", 0.08),
    ("pillar_box", 0.04),
    ("pillar_round", 0.03),
    ("partition", 0.07),
    ("glass_partition", 0.06),
    ("black_panel", 0.05),
    ("chair", 0.08),
    ("pallet", 0.03),
)
AGAINST_WALL = ("shelf", "cabinet", "black_panel")


@dataclass
class RoomSpace:
    """Free plan space of a room for placing things (AABB rejection tests)."""

    room: Room
    reserved: list[Rect] = field(default_factory=list)
    taken: list[Rect] = field(default_factory=list)

    def fits(self, r: Rect, gap: float = 0.15, reserved: bool = True) -> bool:
        if not r.inside(self.room.rect.grow(-0.01)):
            return False
        if reserved and any(r.overlaps(k) for k in self.reserved):
            return False
        return not any(r.overlaps(k, gap) for k in self.taken)

    def place(
        self, t: Thing, rng: np.random.Generator, against_wall: bool, tries: int = 40
    ) -> bool:
        """Draw a pose for ``t`` that fits; sets it and marks the space taken."""
        rect = self.room.rect
        sx, sy = t.size[0], t.size[1]
        for _ in range(tries):
            if against_wall:
                side = ("s", "e", "n", "w")[int(rng.integers(4))]
                fr = WallFrame.of(rect, side)
                if fr.length < sx + 0.2:
                    continue
                u = rng.uniform(sx / 2 + 0.05, fr.length - sx / 2 - 0.05)
                x, y = fr.point(u, sy / 2 + 0.02)
                yaw = fr.yaw + np.pi
            else:
                x = (
                    rng.uniform(rect.x0 + sx / 2, rect.x1 - sx / 2)
                    if rect.w > sx
                    else rect.center[0]
                )
                y = (
                    rng.uniform(rect.y0 + sy / 2, rect.y1 - sy / 2)
                    if rect.h > sy
                    else rect.center[1]
                )
                yaw = rng.choice([0.0, np.pi / 2]) + (
                    rng.uniform(-0.4, 0.4) if rng.random() < 0.4 else 0.0
                )
            t.x, t.y, t.yaw = float(x), float(y), float(yaw)
            if self.fits(t.rect):
                self.taken.append(t.rect)
                t.room = self.room.id
                return True
        return False

    def clear_of_things(self, x: np.ndarray, y: np.ndarray, margin: float) -> np.ndarray:
        """Points at least ``margin`` from the walls and from every placed thing's footprint."""
        ok = self.room.rect.contains(x, y, margin)
        for r in self.taken:
            ok &= ~r.grow(margin).contains(x, y)
        return ok


@dataclass
class Furnished:
    room: Room
    space: RoomSpace
    things: list[Thing]
    walks: dict[int, list[tuple[float, float]]]  # corridor id -> [door point, knee, hub]
    platform: PlacedPlatform | None = None
    platform_walk: list[tuple[float, float]] = field(default_factory=list)  # hub .. approach
    bays: list[tuple[float, float, float]] = field(default_factory=list)  # free car bays
    car: Thing | None = None


def walk_to_hub(room: Room, door: Door, hub: tuple[float, float]) -> list[tuple[float, float]]:
    """Door point (on the wall line), the knee, the hub: straight in, then along."""
    d = room.door_point(door)
    knee = (d[0], hub[1]) if door.side in ("s", "n") else (hub[0], d[1])
    pts = [d, knee, hub]
    out = [pts[0]]
    for p in pts[1:]:
        if np.hypot(p[0] - out[-1][0], p[1] - out[-1][1]) > 1e-6:
            out.append(p)
    return out


def _walk_rects(pts: list[tuple[float, float]], half: float) -> list[Rect]:
    return [segment_rect(a, b, half) for a, b in zip(pts[:-1], pts[1:], strict=True)]


def _platform_walk(pp: PlacedPlatform, hub: tuple[float, float]) -> list[tuple[float, float]]:
    """Hub -> along the wall to the approach's u -> towards the wall to the approach point."""
    fr = pp.frame
    eu, ev = fr._axes()
    o = np.asarray(fr.origin)
    v_h = float((np.asarray(hub) - o) @ ev)
    k0 = fr.point(pp.u_f - APPROACH, v_h)
    return [hub, k0, pp.approach_point()]


def _draw_hub(room: Room, rng: np.random.Generator) -> tuple[float, float]:
    r = room.rect
    if room.grid is not None:
        g = room.grid
        return (float(rng.choice(g.aisles_x)), float(rng.choice(g.aisles_y)))
    x = rng.uniform(r.x0 + HUB_MARGIN, r.x1 - HUB_MARGIN) if r.w > 2 * HUB_MARGIN else r.center[0]
    y = rng.uniform(r.y0 + HUB_MARGIN, r.y1 - HUB_MARGIN) if r.h > 2 * HUB_MARGIN else r.center[1]
    return (float(x), float(y))


def _layout_walks(room: Room, rng: np.random.Generator, avoid: list[Rect]) -> tuple:
    """Hub, walkways and (for a platform room) the platform, drawn until they do not cross."""
    for _ in range(60):
        pp = place_platform(room, rng, avoid) if room.platform is not None else None
        hub = _draw_hub(room, rng)
        walks = {d.corridor: walk_to_hub(room, d, hub) for d in room.doors}
        if room.platform is None:
            return hub, walks, None, []
        if pp is None:
            continue
        fp = pp.footprint(grow=0.3)
        ev = pp.frame._axes()[1]
        v_h = float((np.asarray(hub) - np.asarray(pp.frame.origin)) @ ev)
        if v_h < pp.spec.deck_depth + pp.spec.lane_width + 2.2:
            continue
        pw = _platform_walk(pp, hub)
        lines = [*walks.values(), pw]
        if any(r.overlaps(fp) for pts in lines for r in _walk_rects(pts, 0.9)):
            continue
        return hub, walks, pp, pw
    room.platform = None  # no room for it after all
    hub = _draw_hub(room, rng)
    return hub, {d.corridor: walk_to_hub(room, d, hub) for d in room.doors}, None, []


def furnish_room(
    room: Room, rng: np.random.Generator, avoid: list[Rect] | None = None
) -> Furnished:
    """Hub, walkways, platform and things of ``room``; ``avoid``: areas kept free (windows)."""
    avoid = list(avoid or [])
    hub, walks, pp, pw = _layout_walks(room, rng, avoid)
    room.hub = hub
    space = RoomSpace(room, reserved=list(avoid))
    for pts in walks.values():
        space.reserved += _walk_rects(pts, WALK_HALF)
    space.reserved += _walk_rects(pw, WALK_HALF)
    space.reserved.append(segment_rect(hub, hub, HUB_HALF))
    space.reserved += [door_zone(room, d) for d in room.doors]
    if pp is not None:
        space.reserved.append(pp.footprint(grow=0.5))
        a = pp.approach_point()
        space.reserved.append(segment_rect(a, pp.frame.point(pp.u_f, pp.v_lane), WALK_HALF))
    fur = Furnished(room, space, [], walks, pp, pw)
    if room.kind == "car_park":
        _car_park(fur, rng)
        return fur
    density = rng.uniform(0.03, 0.10)
    n = int(round(density * room.rect.area))
    kinds = [k for k, _ in CLUTTER_KINDS]
    w = np.array([p for _, p in CLUTTER_KINDS])
    for _ in range(n):
        kind = str(rng.choice(kinds, p=w / w.sum()))
        if kind.startswith("pillar") and min(room.rect.w, room.rect.h) < 8.0:
            continue
        t = draw_thing(kind, rng, room.height)
        if space.place(t, rng, against_wall=kind in AGAINST_WALL):
            fur.things.append(t)
    return fur


def _car_park(fur: Furnished, rng: np.random.Generator) -> None:
    room, space = fur.room, fur.space
    g = room.grid
    assert g is not None
    pillar = Thing(
        "pillar_box",
        room.id,
        0.0,
        0.0,
        0.0,
        (g.size, g.size, room.height),
        {},
        0.0,
        float(np.round(rng.uniform(0.55, 0.8), 3)),
        movable=False,
    )
    for x in g.xs:
        for y in g.ys:
            t = pillar.at(x, y, 0.0, "both", None)
            t.room = room.id
            fur.things.append(t)
            space.taken.append(t.rect)
    car = car_model(rng)
    fur.car = car
    off = g.size / 2 + 0.45 + car.size[1] / 2
    for y in g.ys:
        for x0, x1 in zip(g.xs[:-1], g.xs[1:], strict=True):
            for sgn in (-1, 1):
                spot = ((x0 + x1) / 2, y + sgn * off, 0.0 if rng.random() < 0.5 else np.pi)
                t = car.at(*spot, "both", None)
                t.room = room.id
                if not space.fits(t.rect, gap=0.05):
                    continue
                if rng.random() < 0.8:
                    fur.things.append(t)
                    space.taken.append(t.rect)
                else:
                    fur.bays.append(spot)
    for _ in range(int(rng.integers(0, 6))):  # a few boxes and pallets against the walls
        t = draw_thing(str(rng.choice(["boxes", "pallet", "cabinet"])), rng, room.height)
        if space.place(t, rng, against_wall=True):
            fur.things.append(t)
