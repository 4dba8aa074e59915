"""The floor plan of a procedural world: rooms joined by straight corridors, drawn from a seed.

Rooms are axis-aligned rectangles (4-25 m a side, 2.5-6 m high; a car park 20-32 m with a
regular pillar grid; a hall with a mezzanine large enough for its ramp or stairs). They are
placed one by one: a new room hangs off a side of a placed room at the end of a straight
corridor 5-40 m long and 1.6-3.5 m wide, anywhere it keeps >= 1.2 m from everything else, so
the plan is a tree; dead-end corridor stubs are added after. Some corridors get perfectly
featureless stretches (one of them, when drawn, is featureless over its whole length and leads
into a room). Everything here is plan geometry; ``shell`` and ``rooms`` turn it into meshes.
"""

from __future__ import annotations

import numpy as np

from paloc.sim.procedural.geometry import OPPOSITE, SIDES, Rect
from paloc.sim.procedural.plan import (
    Corridor,
    Door,
    FloorPlan,
    PillarGrid,
    PlatformSpec,
    Room,
)

GAP = 1.2  # m between unrelated rectangles (two 0.2 m walls and air)
DOOR_MARGIN = 0.8  # m of wall kept between an opening and a room corner or another opening
CORRIDOR_LENGTH = (5.0, 40.0)
CORRIDOR_WIDTH = (1.6, 3.5)
ROOM_SIZE = (4.0, 25.0)
ROOM_HEIGHT = (2.5, 6.0)
CAR_PARK_SIZE = (20.0, 32.0)
CAR_PARK_HEIGHT = (2.6, 3.2)
PLATFORM_RISE = (0.5, 4.0)


def _q(x: float, step: float = 0.05) -> float:
    """Round drawn dimensions to 5 cm (readable metadata, no sliver geometry)."""
    return float(round(float(np.round(x / step)) * step, 6))


# --------------------------------------------------------------------------------------------
def _pillar_grid(rect: Rect, rng: np.random.Generator) -> PillarGrid:
    """Pillar lines every 7.5-8.5 m with >= 3 m to the walls, centred; walkways half-way."""

    def lines(a: float, b: float, s: float) -> tuple[list[float], list[float]]:
        n = int(np.floor((b - a - 6.0) / s)) + 1
        m = (b - a - (n - 1) * s) / 2
        ls = [a + m + i * s for i in range(n)]
        return ls, [(ls[i] + ls[i + 1]) / 2 for i in range(n - 1)]

    sx, sy = _q(rng.uniform(7.5, 8.5)), _q(rng.uniform(7.5, 8.5))
    xs, ax = lines(rect.x0, rect.x1, sx)
    ys, ay = lines(rect.y0, rect.y1, sy)
    return PillarGrid(xs, ys, _q(rng.uniform(0.5, 0.7)), ax, ay)


def _door_slots(room: Room, side: str, width: float) -> list[float] | tuple[float, float]:
    """Where an opening of ``width`` may be centred on a side: the car park's walkway lines
    (a list), or an interval (a, b) for other rooms."""
    a, b = room.rect.side_span(side)
    m = width / 2 + DOOR_MARGIN
    if room.grid is not None:
        ls = room.grid.aisles_x if side in ("s", "n") else room.grid.aisles_y
        return [v for v in ls if a + m <= v <= b - m]
    return (a + m, b - m)


def _door_ok(room: Room, side: str, center: float, width: float) -> bool:
    for d in room.doors:
        if d.side == side and abs(d.center - center) < (d.width + width) / 2 + DOOR_MARGIN:
            return False
    return True


def _pick_center(room: Room, side: str, width: float, rng: np.random.Generator) -> float | None:
    slots = _door_slots(room, side, width)
    if isinstance(slots, list):
        if not slots:
            return None
        return float(slots[int(rng.integers(len(slots)))])
    a, b = slots
    if b < a:
        return None
    return _q(rng.uniform(a, b))


def _corridor_rect(axis: str, u0: float, u1: float, center: float, width: float) -> Rect:
    """The corridor's footprint from its span along ``axis`` and its centre line across."""
    hw = width / 2
    if axis == "x":
        return Rect(u0, center - hw, u1, center + hw)
    return Rect(center - hw, u0, center + hw, u1)


def _corridor_from(room: Room, side: str, center: float, length: float) -> tuple[str, float, float]:
    """Axis and u-span of a corridor leaving ``room`` through ``side``."""
    line = room.rect.side_line(side)
    axis = "y" if side in ("s", "n") else "x"
    if side in ("n", "e"):
        return axis, line, line + length
    return axis, line - length, line


def _draw_room_size(rng: np.random.Generator, kind: str, need: float = 0.0) -> tuple[float, float]:
    lo, hi = CAR_PARK_SIZE if kind == "car_park" else ROOM_SIZE
    lo = max(lo, need)
    return _q(rng.uniform(lo, max(lo, hi))), _q(rng.uniform(lo, max(lo, hi)))


def _draw_platform(rng: np.random.Generator) -> PlatformSpec:
    rise = _q(rng.uniform(*PLATFORM_RISE))
    kind = "stairs" if rise > 1.5 or rng.random() < 0.4 else "ramp"
    if kind == "ramp":
        run = _q(rise / rng.uniform(1 / 10, 1 / 6))
        steps = 0
    else:
        steps = int(np.ceil(rise / 0.18))
        run = _q(steps * rng.uniform(0.27, 0.31), 0.01)
    deck, lane = _q(rng.uniform(2.4, 3.4)), _q(rng.uniform(1.5, 2.0))
    landing = _q((deck + lane) / 4 + rng.uniform(1.0, 1.4))
    return PlatformSpec(rise, kind, run, deck, lane, landing, steps)


def _albedo(rng: np.random.Generator) -> dict:
    return {
        "wall": float(np.round(rng.uniform(0.45, 0.85), 3)),
        "floor": float(np.round(rng.uniform(0.2, 0.5), 3)),
        "ceiling": float(np.round(rng.uniform(0.6, 0.9), 3)),
    }


def draw_floor_plan(seed: int, n_rooms: int | None = None) -> FloorPlan:
    """Rooms, corridors and stubs of world ``seed``; ``n_rooms`` (3-8) overrides the draw."""
    rng = np.random.default_rng([int(seed), 100])
    n = int(rng.integers(3, 9)) if n_rooms is None else int(n_rooms)
    if not 1 <= n <= 12:
        raise ValueError(f"rooms must be 1..12, got {n}")
    car_park = int(rng.integers(n)) if rng.random() < 0.6 else None
    platform_room = None
    if rng.random() < 0.75:
        choices = [i for i in range(n) if i != car_park]
        platform_room = int(choices[int(rng.integers(len(choices)))]) if choices else None
    long_room = int(rng.integers(1, n)) if n > 1 and rng.random() < 0.75 else None
    platforms: dict[int, PlatformSpec] = {}
    if platform_room is not None:
        platforms[platform_room] = _draw_platform(rng)
    draw = _PlanDraw(rng, car_park, long_room, platforms)
    for i in range(1, n):
        if not any(draw.try_room(i) for _attempt in range(400)):
            raise RuntimeError(f"seed {seed}: could not place room {i}")
    for _ in range(int(rng.choice([0, 1, 1, 2]))):  # dead-end stubs (180-degree turns)
        for _attempt in range(100):
            if draw.try_stub():
                break
    _draw_featureless(draw.corridors, rng)
    # platform rooms: the mezzanine hall is high enough for the deck and 2.5 m headroom
    for i, spec in platforms.items():
        draw.rooms[i].platform = spec
        draw.rooms[i].height = max(draw.rooms[i].height, _q(spec.rise + 2.5))
    long_corridor = next((c.id for c in draw.corridors if c.fully_featureless), None)
    return FloorPlan(int(seed), draw.rooms, draw.corridors, car_park, platform_room, long_corridor)


class _PlanDraw:
    """The plan while it is drawn: rooms hang off placed rooms at the end of a corridor, each
    attempt keeping ``GAP`` from everything already ``taken``; the rng is drawn in plan order."""

    def __init__(
        self,
        rng: np.random.Generator,
        car_park: int | None,
        long_room: int | None,
        platforms: dict[int, PlatformSpec],
    ) -> None:
        self.rng = rng
        self.car_park = car_park
        self.long_room = long_room
        # along the wall: approach, flight, landing and margins; across: deck, lane, walkway
        self.needs = {
            i: max(s.run + s.landing + 5.0, s.deck_depth + s.lane_width + 5.0)
            for i, s in platforms.items()
        }
        size0 = _draw_room_size(rng, self.kind_of(0), self.needs.get(0, 0.0))
        self.rooms = [self.new_room(0, 0.0, 0.0, size0, self.kind_of(0))]
        self.corridors: list[Corridor] = []
        self.taken: list[Rect] = [self.rooms[0].rect]

    def kind_of(self, i: int) -> str:
        return "car_park" if i == self.car_park else "room"

    def new_room(self, i: int, x0: float, y0: float, size: tuple[float, float], kind: str) -> Room:
        rect = Rect(x0, y0, x0 + size[0], y0 + size[1])
        room = Room(i, rect, 0.0, kind, albedo=_albedo(self.rng))
        if kind == "car_park":
            room.height = _q(self.rng.uniform(*CAR_PARK_HEIGHT))
            room.grid = _pillar_grid(rect, self.rng)
        else:
            room.height = _q(self.rng.uniform(*ROOM_HEIGHT))
        return room

    def clear(self, rect: Rect, ignore: list[Rect]) -> bool:
        return all(rect.gap(o) >= GAP for o in self.taken if o not in ignore)

    def draw_exit(self) -> tuple[Room, str, float]:
        """A placed room, one of its sides and the width of a corridor leaving through it."""
        parent = self.rooms[int(self.rng.integers(len(self.rooms)))]
        side = SIDES[int(self.rng.integers(4))]
        return parent, side, _q(self.rng.uniform(*CORRIDOR_WIDTH))

    def corridor_length(self, i: int) -> float:
        """Mostly 5-15 m; 15-40 m sometimes; 20-40 m to the room behind the long corridor."""
        if i == self.long_room:
            return _q(self.rng.uniform(20.0, CORRIDOR_LENGTH[1]))
        if self.rng.random() < 0.7:
            return _q(self.rng.uniform(CORRIDOR_LENGTH[0], 15.0))
        return _q(self.rng.uniform(15.0, CORRIDOR_LENGTH[1]))

    def try_room(self, i: int) -> bool:
        """One attempt at room ``i`` at the end of a new corridor; False when it does not fit."""
        kind = self.kind_of(i)
        parent, side, width = self.draw_exit()
        length = self.corridor_length(i)
        size = _draw_room_size(self.rng, kind, self.needs.get(i, 0.0))
        center = _pick_center(parent, side, width, self.rng)
        if center is None or not _door_ok(parent, side, center, width):
            return False
        axis, u0, u1 = _corridor_from(parent, side, center, length)
        c_rect = _corridor_rect(axis, u0, u1, center, width)
        # the new room's facing side touches the corridor's far end
        room = self.new_room(i, 0.0, 0.0, size, kind)
        off = _pick_center(room, OPPOSITE[side], width, self.rng)  # in the room at the origin
        if off is None:
            return False
        x0, y0 = _room_origin(side, center - off, u0, u1, size)
        r_rect = Rect(x0, y0, x0 + size[0], y0 + size[1])
        if not self.clear(c_rect, [parent.rect]) or not self.clear(r_rect, []):
            return False
        room.rect = r_rect
        if room.grid is not None:  # the grid was drawn for the room at the origin
            room.grid = _shifted(room.grid, x0, y0)
        h_c = _q(self.rng.uniform(2.3, min(3.2, parent.height, room.height)))
        ends = (parent.id, i) if side in ("n", "e") else (i, parent.id)
        corr = self.join(parent, side, center, (axis, u0, u1), width, h_c, ends)
        if i == self.long_room:  # a room entered from a long corridor featureless end to end
            corr.featureless = [(u0, u1)]
            corr.fully_featureless = True
        room.doors.append(Door(OPPOSITE[side], center, width, h_c, corr.id))
        self.rooms.append(room)
        self.taken += [c_rect, r_rect]
        return True

    def try_stub(self) -> bool:
        """One attempt at a dead-end corridor 5-15 m long; False when it does not fit."""
        parent, side, width = self.draw_exit()
        length = _q(self.rng.uniform(5.0, 15.0))
        center = _pick_center(parent, side, width, self.rng)
        if center is None or not _door_ok(parent, side, center, width):
            return False
        axis, u0, u1 = _corridor_from(parent, side, center, length)
        c_rect = _corridor_rect(axis, u0, u1, center, width)
        if not self.clear(c_rect, [parent.rect]):
            return False
        h_c = _q(self.rng.uniform(2.3, min(3.2, parent.height)))
        ends = (parent.id, None) if side in ("n", "e") else (None, parent.id)
        self.join(parent, side, center, (axis, u0, u1), width, h_c, ends)
        self.taken.append(c_rect)
        return True

    def join(
        self,
        parent: Room,
        side: str,
        center: float,
        span: tuple[str, float, float],
        width: float,
        height: float,
        ends: tuple[int | None, int | None],
    ) -> Corridor:
        """A new corridor leaving ``parent`` through a new door in ``side``."""
        axis, u0, u1 = span
        cid = len(self.corridors)
        corr = Corridor(cid, axis, center, u0, u1, width, height, ends, albedo=_albedo(self.rng))
        self.corridors.append(corr)
        parent.doors.append(Door(side, center, width, height, cid))
        return corr


def _room_origin(
    side: str, a0: float, u0: float, u1: float, size: tuple[float, float]
) -> tuple[float, float]:
    """The corner of a room whose ``side``-facing wall starts at ``a0`` at the corridor's end."""
    if side == "n":
        return a0, u1
    if side == "s":
        return a0, u0 - size[1]
    if side == "e":
        return u1, a0
    return u0 - size[0], a0


def _shifted(g: PillarGrid, x0: float, y0: float) -> PillarGrid:
    return PillarGrid(
        [x + x0 for x in g.xs],
        [y + y0 for y in g.ys],
        g.size,
        [x + x0 for x in g.aisles_x],
        [y + y0 for y in g.aisles_y],
    )


def _draw_featureless(corridors: list[Corridor], rng: np.random.Generator) -> None:
    """A featureless stretch of 4-15 m in half the corridors of 6 m or more."""
    for corr in corridors:
        if not corr.fully_featureless and corr.length >= 6.0 and rng.random() < 0.5:
            ln = _q(rng.uniform(4.0, min(corr.length - 1.0, 15.0)))
            a = _q(rng.uniform(corr.u0 + 0.5, corr.u1 - 0.5 - ln))
            corr.featureless = [(a, a + ln)]
