"""An open walking route through the floor plan: a random walk over rooms and corridors.

From a start (a room's hub, or somewhere inside a corridor) the walk keeps choosing: go up and
back down a room's platform (once), leave through a corridor it has not taken yet (taken ones
are less likely), walk a dead-end stub to its end and back, turn back in the middle of a
corridor, or, in a dead-end room, turn round at the hub. Inside rooms it only follows the
walkways (``rooms``); in corridors it follows the centre line. It stops once it is longer than
needed. Every reversal (a near-180-degree change of direction) becomes a *cusp*: the motion
designer stops there and turns on the spot, so the route's legs are the pieces between cusps.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from paloc.sim.procedural.building import Building
from paloc.sim.procedural.plan import Corridor

STUB_END = 1.2  # m short of a dead end's wall


@dataclass
class Vertex:
    x: float
    y: float
    radius: float = 0.0
    cusp: bool = False


@dataclass
class Route:
    vertices: list[Vertex]
    start: dict
    events: list[str] = field(default_factory=list)
    rooms: list[int] = field(default_factory=list)
    corridors: list[int] = field(default_factory=list)

    @property
    def length(self) -> float:
        p = np.array([(v.x, v.y) for v in self.vertices])
        return float(np.linalg.norm(np.diff(p, axis=0), axis=1).sum())

    def legs(self) -> list[list[Vertex]]:
        """The pieces between cusps (each ends where the next starts)."""
        out, cur = [], [self.vertices[0]]
        for v in self.vertices[1:]:
            cur.append(v)
            if v.cusp:
                out.append(cur)
                cur = [v]
        if len(cur) > 1:
            out.append(cur)
        return out


class _Walk:
    def __init__(self, bld: Building, rng: np.random.Generator):
        self.bld, self.rng = bld, rng
        self.v: list[Vertex] = []
        self.events: list[str] = []
        self.used: dict[int, int] = {}
        self.rooms: list[int] = []
        self.corridors: list[int] = []
        self.platform_done: set[int] = set()

    def radius(self) -> float:
        r = self.rng.uniform(0.5, 1.5)
        return float(0.5 if self.rng.random() < 0.2 else r)  # some tight turns

    def add(self, x: float, y: float, radius: float | None = None, cusp: bool = False) -> None:
        if self.v and np.hypot(x - self.v[-1].x, y - self.v[-1].y) < 1e-6:
            self.v[-1].cusp |= cusp
            return
        self.v.append(Vertex(float(x), float(y), self.radius() if radius is None else radius, cusp))

    def length(self) -> float:
        p = np.array([(v.x, v.y) for v in self.v])
        return float(np.linalg.norm(np.diff(p, axis=0), axis=1).sum()) if len(p) > 1 else 0.0

    # -- pieces -------------------------------------------------------------------------------
    def hub_to_door(self, room: int, corr: int) -> None:
        fur = self.bld.furnished[room]
        for x, y in reversed(fur.walks[corr][:-1]):
            self.add(x, y)

    def door_to_hub(self, room: int, corr: int) -> None:
        fur = self.bld.furnished[room]
        for x, y in fur.walks[corr][1:]:
            self.add(x, y)
        self.rooms.append(room)

    def corridor(self, c: Corridor, from_room: int) -> int | None:
        """Walk corridor ``c`` from ``from_room``'s door; returns the room reached (or None when
        it turned back, then it is at ``from_room``'s door again)."""
        self.corridors.append(c.id)
        self.used[c.id] = self.used.get(c.id, 0) + 1
        forward = c.rooms[0] == from_room
        other = c.rooms[1] if forward else c.rooms[0]
        u_in, u_out = (c.u0, c.u1) if forward else (c.u1, c.u0)
        sgn = 1.0 if forward else -1.0
        if other is None:  # dead-end stub: to its end and back
            self.add(*c.point(u_out - sgn * STUB_END), radius=0.0, cusp=True)
            self.add(*c.point(u_in), radius=0.0)
            self.events.append(f"stub corridor{c.id}: walk to the dead end and back")
            return None
        if c.length >= 10.0 and self.rng.random() < 0.1:
            u = u_in + sgn * self.rng.uniform(0.35, 0.65) * c.length
            self.add(*c.point(u), radius=0.0, cusp=True)
            self.add(*c.point(u_in), radius=0.0)
            self.events.append(f"corridor{c.id}: turn back half-way")
            return None
        self.add(*c.point(u_out), radius=0.0)
        return other

    def platform(self, room: int) -> None:
        fur = self.bld.furnished[room]
        pp = fur.platform
        for x, y in fur.platform_walk[1:]:
            self.add(x, y)
        for x, y, r, cusp in pp.route()[1:]:
            self.add(x, y, radius=r if r > 0 else 0.0, cusp=cusp)
        for x, y in reversed(fur.platform_walk[:-1]):
            self.add(x, y)
        self.platform_done.add(room)
        self.events.append(f"room{room}: up the {pp.spec.kind} to the platform and back")

    # -- the walk -----------------------------------------------------------------------------
    def run(self, need: float, start: dict) -> None:
        plan = self.bld.plan
        room = start.get("room")
        came: int | None = None
        if start["kind"] == "corridor":
            c = plan.corridors[start["corridor"]]
            self.add(*c.point(start["u"]), radius=0.0)
            target_end = start["toward"]
            r = c.rooms[target_end]
            self.corridors.append(c.id)
            self.used[c.id] = 1
            u_out = c.u1 if target_end == 1 else c.u0
            self.add(*c.point(u_out), radius=0.0)
            room, came = r, c.id
            self.door_to_hub(room, c.id)
        else:
            hub = plan.rooms[room].hub
            self.add(*hub)
            self.rooms.append(room)
        for _ in range(500):
            if self.length() >= need:
                break
            fur = self.bld.furnished[room]
            if (
                fur.platform is not None
                and room not in self.platform_done
                and self.rng.random() < 0.9
            ):
                self.platform(room)
                continue
            doors = [d.corridor for d in plan.rooms[room].doors]
            options = [c for c in doors if c != came]
            if start.get("first") is not None and not self.corridors:
                options = [start["first"]]
            if not options or (came is not None and self.rng.random() < 0.08):
                # go back the way it came (a reversal at the hub becomes a cusp below)
                self.events.append(f"room{room}: back the way it came")
                options = [came] if came is not None else doors
            w = np.array([1.0 if self.used.get(c, 0) else 3.0 for c in options])
            cid = int(options[int(self.rng.choice(len(options), p=w / w.sum()))])
            self.hub_to_door(room, cid)
            nxt = self.corridor(plan.corridors[cid], room)
            if nxt is None:
                self.door_to_hub(room, cid)
                came = cid
                continue
            room, came = nxt, cid
            self.door_to_hub(room, cid)


def _merge_close(vs: list[Vertex], tol: float = 0.5) -> list[Vertex]:
    """Drop vertices within ``tol`` of the previous one (a knee next to a hub would make two
    right angles a few cm apart, i.e. a U-turn no fillet can round)."""
    out = [vs[0]]
    for v in vs[1:]:
        if np.hypot(v.x - out[-1].x, v.y - out[-1].y) < tol:
            out[-1].cusp |= v.cusp
            continue
        out.append(v)
    return out


def _mark_reversals(vs: list[Vertex], limit_deg: float = 150.0) -> None:
    """A vertex where the route turns by more than ``limit_deg`` becomes a cusp."""
    for i in range(1, len(vs) - 1):
        a = np.array([vs[i].x - vs[i - 1].x, vs[i].y - vs[i - 1].y])
        b = np.array([vs[i + 1].x - vs[i].x, vs[i + 1].y - vs[i].y])
        ang = np.degrees(np.arctan2(a[0] * b[1] - a[1] * b[0], a @ b))
        if abs(ang) > limit_deg:
            vs[i].cusp = True


def plan_route(bld: Building, need: float, rng: np.random.Generator) -> Route:
    """A route at least ``need`` metres long (the motion designer uses what it needs)."""
    plan = bld.plan
    through = [c for c in plan.corridors if None not in c.rooms and c.length >= 6.0]
    start: dict
    if plan.long_corridor is not None and rng.random() < 0.6:
        # start towards the long featureless corridor, which leads into a room
        c = plan.corridors[plan.long_corridor]
        room = c.rooms[0] if rng.random() < 0.5 else c.rooms[1]
        start = {"kind": "room", "room": room, "first": c.id}
    elif through and rng.random() < 0.4:
        c = through[int(rng.integers(len(through)))]
        u = float(rng.uniform(c.u0 + 2.0, c.u1 - 2.0))
        start = {"kind": "corridor", "corridor": c.id, "u": u, "toward": int(rng.integers(2))}
    else:
        start = {"kind": "room", "room": int(rng.integers(len(plan.rooms)))}
    walk = _Walk(bld, rng)
    walk.run(need, start)
    walk.v = _merge_close(walk.v)
    _mark_reversals(walk.v)
    walk.v[0].cusp = False
    return Route(walk.v, start, walk.events, walk.rooms, walk.corridors)
