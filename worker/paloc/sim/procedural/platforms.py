"""A raised platform or mezzanine against a room wall, reached by a ramp or a flight of stairs.

Plan in the wall's frame (u along the wall, v into the room; ``WallFrame``): the deck spans
u in [u_f, u_b], v in [0, deck]; the ramp/flight runs beside it, v in [deck, deck + lane], from
its foot at u_f (z = 0) to u_t = u_f + run (z = rise); a landing at the deck's height fills
u in [u_t, u_b] beside the deck. Walking up, one makes a tight U-turn on the landing onto the
deck (a switchback), walks along the deck, turns round at its end and comes back down.
Balustrades 1 m high close every open edge; a deck 2.3 m or more up is a 0.3 m slab on
pillars with free space under it (a mezzanine), a lower one is solid.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np

from paloc.sim.mesh_builder import Builder
from paloc.sim.procedural.geometry import Rect, WallFrame
from paloc.sim.procedural.plan import Door, PlatformSpec, Room
from paloc.sim.scene_types import Part

RAIL = 1.0
APPROACH = 2.5  # m of straight lane before the foot


@dataclass
class PlacedPlatform:
    spec: PlatformSpec
    frame: WallFrame
    u_f: float
    room: int

    @property
    def u_t(self) -> float:
        return self.u_f + self.spec.run

    @property
    def u_b(self) -> float:
        return self.u_t + self.spec.landing

    @property
    def v_lane(self) -> float:
        return self.spec.deck_depth + self.spec.lane_width / 2

    @property
    def v_deck(self) -> float:
        return self.spec.deck_depth / 2

    def footprint(self, grow: float = 0.0) -> Rect:
        s = self.spec
        return self.frame.rect(
            self.u_f - grow, self.u_b + grow, 0.0, s.deck_depth + s.lane_width + grow
        )

    def floor_fn(self) -> Callable[[np.ndarray, np.ndarray], np.ndarray]:
        """z of the walking surface (ramp: the slope; stairs: the line of the treads' front
        edges) or -inf off the platform."""
        s, fr = self.spec, self.frame
        eu, ev = fr._axes()
        o = np.asarray(fr.origin)

        def f(x: np.ndarray, y: np.ndarray) -> np.ndarray:
            dx, dy = np.asarray(x) - o[0], np.asarray(y) - o[1]
            u = dx * eu[0] + dy * eu[1]
            v = dx * ev[0] + dy * ev[1]
            lane = (v >= s.deck_depth) & (v <= s.deck_depth + s.lane_width)
            deck = (v >= 0) & (v < s.deck_depth) & (u >= self.u_f) & (u <= self.u_b)
            flight = lane & (u >= self.u_f) & (u <= self.u_t)
            landing = lane & (u > self.u_t) & (u <= self.u_b)
            z = np.full(np.shape(u), -np.inf)
            line = s.rise * (u - self.u_f) / s.run
            if s.kind == "stairs":  # the nosing line (front edges of the treads)
                line = np.minimum(s.rise, line + s.rise / s.steps)
            z = np.where(flight, line, z)
            return np.where(deck | landing, s.rise, z)

        return f

    def route(self) -> list[tuple[float, float, float, bool]]:
        """Walk from the foot up, U-turn onto the deck, to its end (cusp), and back down:
        (x, y, corner radius, cusp) vertices, starting and ending at the approach point."""
        fr = self.frame
        vl, vd = self.v_lane, self.v_deck
        r_u = 0.45 * (vl - vd)
        uc = self.u_b - 0.75
        a = (self.u_f - APPROACH, vl)
        up = [(self.u_f, vl, 0.0), (uc, vl, r_u), (uc, vd, r_u)]
        end = (self.u_f + 1.1, vd)
        pts = [(*a, 0.0, False)] + [(u, v, r, False) for u, v, r in up]
        pts.append((*end, 0.0, True))
        pts += [(u, v, r, False) for u, v, r in reversed(up)] + [(*a, 0.0, False)]
        out = []
        for u, v, r, cusp in pts:
            x, y = fr.point(u, v)
            out.append((x, y, r, cusp))
        return out

    def approach_point(self) -> tuple[float, float]:
        return self.frame.point(self.u_f - APPROACH, self.v_lane)

    def station(self) -> tuple[float, float, float]:
        x, y = self.frame.point((self.u_f + self.u_t) / 2, self.v_deck)
        return (x, y, self.spec.rise + 1.5)

    def summary(self) -> dict:
        s = self.spec
        return {
            "room": self.room,
            "kind": s.kind,
            "rise": s.rise,
            "run": s.run,
            "slope_deg": float(np.round(np.degrees(np.arctan2(s.rise, s.run)), 2)),
            "steps": s.steps,
            "deck_depth": s.deck_depth,
            "lane_width": s.lane_width,
            "landing": s.landing,
            "mezzanine": bool(s.rise >= 2.3),
            "footprint": self.footprint().as_list(),
            "side": s.side,
        }


def build_platform(pp: PlacedPlatform, albedo: float = 0.5) -> list[Part]:
    """Meshes of the deck, landing, ramp/stairs and balustrades, in the world frame."""
    s = pp.spec
    b = Builder()
    D, W, rise = s.deck_depth, s.lane_width, s.rise
    uf, ut, ub = pp.u_f, pp.u_t, pp.u_b
    name = f"room{pp.room}/platform"
    if rise >= 2.3:  # mezzanine: slab on pillars, the space under it free
        b.aabb(f"{name}/deck", (uf, 0.0, rise - 0.3), (ub, D, rise), albedo)
        for u in np.linspace(uf + 0.2, ut - 0.2, max(2, int(np.ceil((ut - uf) / 4.0)) + 1)):
            b.aabb(
                f"{name}/pillar", (u - 0.15, D - 0.35, 0.0), (u + 0.15, D - 0.05, rise - 0.3), 0.7
            )
        # the deck's edge beside the flight is closed down to the floor
        b.aabb(f"{name}/side_wall", (uf, D - 0.05, 0.0), (ut, D, rise - 0.3), albedo)
    else:
        b.aabb(f"{name}/deck", (uf, 0.0, 0.0), (ub, D, rise), albedo)
    b.aabb(f"{name}/landing", (ut, D, 0.0), (ub, D + W, rise), albedo)
    if s.kind == "ramp":
        b.prism_xz(f"{name}/ramp", [(uf, 0.0), (ut, 0.0), (ut, rise)], D, D + W, albedo * 0.9)
    else:
        run = s.run / s.steps
        for i in range(s.steps):
            b.aabb(
                f"{name}/step",
                (uf + i * run, D, 0.0),
                (uf + (i + 1) * run, D + W, (i + 1) * rise / s.steps),
                albedo * 0.9,
            )
    rail = 0.8
    # balustrades: deck/flight edge, deck end, landing outer edge and end
    b.aabb(f"{name}/balustrade", (uf, D - 0.06, rise), (ut, D, rise + RAIL), rail)
    b.aabb(f"{name}/balustrade", (uf, 0.0, rise), (uf + 0.06, D, rise + RAIL), rail)
    b.aabb(f"{name}/balustrade", (ut, D + W, rise), (ub, D + W + 0.06, rise + RAIL), rail)
    if ub < pp.frame.length - 0.01:
        b.aabb(f"{name}/balustrade", (ub - 0.06, 0.0, rise), (ub, D + W, rise + RAIL), rail)
    # handrail and posts on the flight's outer edge
    slope = np.arctan2(rise, s.run)
    b.box(
        f"{name}/handrail",
        ((uf + ut) / 2, D + W + 0.03, rise / 2 + RAIL),
        (np.hypot(s.run, rise), 0.06, 0.06),
        pitch=-slope,
        albedo=rail,
    )
    for u in np.linspace(uf + 0.3, ut - 0.3, max(2, int(s.run / 1.5) + 1)):
        zt = rise * (u - uf) / s.run
        b.box(
            f"{name}/rail_post",
            (u, D + W + 0.03, (zt + RAIL) / 2),
            (0.05, 0.05, zt + RAIL),
            albedo=rail,
        )
    return pp.frame.apply(b.parts)


def place_platform(
    room: Room, rng: np.random.Generator, avoid: Sequence[Rect] = ()
) -> PlacedPlatform | None:
    """Put the room's platform against a side whose span it needs holds no opening (and
    clear of the ``avoid`` areas)."""
    spec = room.platform
    if spec is None:
        return None
    sides = ["s", "e", "n", "w"]
    rng.shuffle(sides)
    for side in sides:
        fr = WallFrame.of(room.rect, side)
        depth = room.rect.h if side in ("s", "n") else room.rect.w
        if fr.length < spec.run + spec.landing + APPROACH + 2.0:
            continue
        if depth < spec.deck_depth + spec.lane_width + 4.5:
            continue
        for _ in range(20):
            u_f = float(rng.uniform(APPROACH + 1.4, fr.length - spec.run - spec.landing))
            pp = PlacedPlatform(spec, fr, u_f, room.id)
            keep = pp.footprint(grow=0.8)
            if any(keep.overlaps(door_zone(room, d)) for d in room.doors):
                continue
            if any(keep.overlaps(a) for a in avoid):
                continue
            spec.side, spec.u0 = side, u_f
            return pp
    return None


def door_zone(room: Room, door: Door) -> Rect:
    """Plan area in front of an opening (inside the room) kept free."""
    fr = WallFrame.of(room.rect, door.side)
    # u of the door in this side's frame: the frame runs from the side's start corner
    a, b = room.rect.side_span(door.side)
    u = door.center - a if door.side in ("s", "e") else b - door.center
    return fr.rect(u - door.width / 2 - 0.6, u + door.width / 2 + 0.6, 0.0, 2.0)
