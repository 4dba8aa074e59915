"""Floors, ceilings and closed walls of the rooms and corridors, with openings cut in them.

Every room and corridor is a free rectangle with a 0.2 m floor slab below z = 0, a 0.2 m ceiling
slab above its height, and 0.2 m walls outside each side. A wall side is cut into boxes around
its *holes* (u interval x z interval along the side): corridor junctions (from the floor to the
corridor's ceiling slab, so the room's wall above is the header), windows, niches and doors. Room
walls run 0.2 m past both corners so corners are closed; a corridor's long walls start 1 mm
inside a room's wall (no coplanar faces) and close on a wall at a dead end. So the free space
is sealed except where a hole is deliberately left (and a window hole holds glass).
"""

from __future__ import annotations

from dataclasses import dataclass

from paloc.sim.mesh_builder import Builder
from paloc.sim.procedural.geometry import Rect, subtract
from paloc.sim.procedural.plan import Corridor, FloorPlan, Room

WALL = 0.2
SLAB = 0.2


@dataclass
class Hole:
    u0: float  # along the side (x on s/n sides, y on e/w sides)
    u1: float
    z0: float
    z1: float
    kind: str  # "opening", "window", "niche", "door"


def side_box(
    rect: Rect, side: str, p: float, q: float, depth0: float = 0.0, depth1: float = WALL
) -> Rect:
    """Plan box outside ``side`` of ``rect`` between ``depth0`` and ``depth1`` (outward),
    spanning [p, q] along the side."""
    if side == "s":
        return Rect(p, rect.y0 - depth1, q, rect.y0 - depth0)
    if side == "n":
        return Rect(p, rect.y1 + depth0, q, rect.y1 + depth1)
    if side == "w":
        return Rect(rect.x0 - depth1, p, rect.x0 - depth0, q)
    return Rect(rect.x1 + depth0, p, rect.x1 + depth1, q)


def wall_boxes(
    a: float, b: float, z0: float, z1: float, holes: list[Hole]
) -> list[tuple[float, float, float, float]]:
    """(u0, u1, z0, z1) boxes covering [a, b] x [z0, z1] except the holes."""
    cuts = sorted(
        {a, b} | {h.u0 for h in holes if a < h.u0 < b} | {h.u1 for h in holes if a < h.u1 < b}
    )
    out: list[tuple[float, float, float, float]] = []
    for u0, u1 in zip(cuts[:-1], cuts[1:], strict=True):
        mid = (u0 + u1) / 2
        zs = [(h.z0, h.z1) for h in holes if h.u0 < mid < h.u1]
        for zz0, zz1 in subtract(z0, z1, zs):
            if out and out[-1][1] == u0 and out[-1][2:] == (zz0, zz1) and not zs:
                out[-1] = (out[-1][0], u1, zz0, zz1)  # merge plain neighbours
            else:
                out.append((u0, u1, zz0, zz1))
    return out


def _wall_side(
    b: Builder,
    name: str,
    rect: Rect,
    side: str,
    span: tuple[float, float],
    height: float,
    holes: list[Hole],
    albedo: float,
) -> None:
    for u0, u1, z0, z1 in wall_boxes(span[0], span[1], -SLAB, height + SLAB, holes):
        r = side_box(rect, side, u0, u1)
        b.aabb(f"{name}/wall_{side}", (r.x0, r.y0, z0), (r.x1, r.y1, z1), albedo)


def _slabs(b: Builder, name: str, rect: Rect, height: float, albedo: dict) -> None:
    b.aabb(f"{name}/floor", (rect.x0, rect.y0, -SLAB), (rect.x1, rect.y1, 0.0), albedo["floor"])
    b.aabb(
        f"{name}/ceiling",
        (rect.x0, rect.y0, height),
        (rect.x1, rect.y1, height + SLAB),
        albedo["ceiling"],
    )


def room_shell(b: Builder, room: Room, holes: dict[str, list[Hole]]) -> None:
    name = f"room{room.id}"
    _slabs(b, name, room.rect, room.height, room.albedo)
    for side in ("s", "e", "n", "w"):
        a, c = room.rect.side_span(side)
        side_holes = list(holes.get(side, []))
        side_holes += [
            Hole(d.span[0], d.span[1], -SLAB, d.height + SLAB, "opening")
            for d in room.doors
            if d.side == side
        ]
        _wall_side(
            b,
            name,
            room.rect,
            side,
            (a - WALL, c + WALL),
            room.height,
            side_holes,
            room.albedo["wall"],
        )


def corridor_shell(b: Builder, corr: Corridor, holes: dict[str, list[Hole]]) -> None:
    name = f"corridor{corr.id}"
    rect = corr.rect
    _slabs(b, name, rect, corr.height, corr.albedo)
    lo = corr.u0 + (0.001 if corr.rooms[0] is not None else -WALL)
    hi = corr.u1 - (0.001 if corr.rooms[1] is not None else -WALL)
    long_sides = ("s", "n") if corr.axis == "x" else ("w", "e")
    for side in long_sides:
        _wall_side(
            b, name, rect, side, (lo, hi), corr.height, holes.get(side, []), corr.albedo["wall"]
        )
    for end in (0, 1):
        if corr.rooms[end] is None:  # dead end: close it
            side = corr.end_side(end)
            a, c = rect.side_span(side)
            _wall_side(
                b, name, rect, side, (a - WALL, c + WALL), corr.height, [], corr.albedo["wall"]
            )


def build_shell(
    b: Builder, plan: FloorPlan, holes: dict[tuple[str, int], dict[str, list[Hole]]]
) -> None:
    """All rooms' and corridors' slabs and walls; ``holes[("room"|"corridor", id)][side]``."""
    for room in plan.rooms:
        room_shell(b, room, holes.get(("room", room.id), {}))
    for corr in plan.corridors:
        corridor_shell(b, corr, holes.get(("corridor", corr.id), {}))
