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

from dataclasses import dataclass, field

import numpy as np

from paloc.sim.procedural.geometry import OPPOSITE, SIDES, Rect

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


@dataclass
class Door:
    side: str
    center: float  # coordinate along the side (x on s/n sides, y on e/w sides)
    width: float
    height: float  # the corridor's ceiling
    corridor: int

    @property
    def span(self) -> tuple[float, float]:
        return (self.center - self.width / 2, self.center + self.width / 2)


@dataclass
class PillarGrid:
    """Regular pillar grid of a car park: pillar lines and the walkway lines between them."""

    xs: list[float]
    ys: list[float]
    size: float
    aisles_x: list[float]  # x of walkway lines running along y (between pillar columns)
    aisles_y: list[float]


@dataclass
class PlatformSpec:
    """A raised platform / mezzanine against a wall, reached by a ramp or stairs (switchback)."""

    rise: float
    kind: str  # "ramp" or "stairs"
    run: float  # horizontal length of the ramp / flight
    deck_depth: float  # from the wall
    lane_width: float  # ramp / flight width
    landing: float  # length of the landing at the top
    steps: int = 0
    side: str | None = None  # chosen when the room is furnished
    u0: float = 0.0  # deck start along the wall (WallFrame u)


@dataclass
class Room:
    id: int
    rect: Rect
    height: float
    kind: str  # "room" or "car_park"
    doors: list[Door] = field(default_factory=list)
    grid: PillarGrid | None = None
    platform: PlatformSpec | None = None
    hub: tuple[float, float] | None = None
    albedo: dict = field(default_factory=dict)

    def door_point(self, door: Door) -> tuple[float, float]:
        line = self.rect.side_line(door.side)
        return (door.center, line) if door.side in ("s", "n") else (line, door.center)


@dataclass
class Corridor:
    id: int
    axis: str  # "x" or "y": the direction it runs in
    c: float  # centre line (y for axis x, x for axis y)
    u0: float
    u1: float
    width: float
    height: float
    rooms: tuple[int | None, int | None]  # room at the u0 end, at the u1 end (None: dead end)
    featureless: list[tuple[float, float]] = field(default_factory=list)  # u intervals
    fully_featureless: bool = False
    albedo: dict = field(default_factory=dict)

    @property
    def length(self) -> float:
        return self.u1 - self.u0

    @property
    def rect(self) -> Rect:
        hw = self.width / 2
        if self.axis == "x":
            return Rect(self.u0, self.c - hw, self.u1, self.c + hw)
        return Rect(self.c - hw, self.u0, self.c + hw, self.u1)

    def point(self, u: float, lateral: float = 0.0) -> tuple[float, float]:
        return (u, self.c + lateral) if self.axis == "x" else (self.c - lateral, u)

    def end_side(self, end: int) -> str:
        """Side of the corridor rectangle at the u0 (0) or u1 (1) end."""
        if self.axis == "x":
            return "w" if end == 0 else "e"
        return "s" if end == 0 else "n"

    def stretch_rect(self, a: float, b: float) -> Rect:
        hw = self.width / 2
        if self.axis == "x":
            return Rect(a, self.c - hw, b, self.c + hw)
        return Rect(self.c - hw, a, self.c + hw, b)


@dataclass
class FloorPlan:
    seed: int
    rooms: list[Room]
    corridors: list[Corridor]
    car_park: int | None
    platform_room: int | None
    long_corridor: int | None

    def rects(self) -> list[Rect]:
        return [r.rect for r in self.rooms] + [c.rect for c in self.corridors]

    def bounds(self) -> Rect:
        rs = self.rects()
        return Rect(
            min(r.x0 for r in rs),
            min(r.y0 for r in rs),
            max(r.x1 for r in rs),
            max(r.y1 for r in rs),
        )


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

    def new_room(i: int, x0: float, y0: float, size: tuple[float, float], kind: str) -> Room:
        rect = Rect(x0, y0, x0 + size[0], y0 + size[1])
        room = Room(i, rect, 0.0, kind, albedo=_albedo(rng))
        if kind == "car_park":
            room.height = _q(rng.uniform(*CAR_PARK_HEIGHT))
            room.grid = _pillar_grid(rect, rng)
        else:
            room.height = _q(rng.uniform(*ROOM_HEIGHT))
        return room

    def kind_of(i: int) -> str:
        return "car_park" if i == car_park else "room"

    platforms: dict[int, PlatformSpec] = {}
    needs: dict[int, float] = {}
    if platform_room is not None:
        spec = _draw_platform(rng)
        platforms[platform_room] = spec
        # along the wall: approach, flight, landing and margins; across: deck, lane, walkway
        needs[platform_room] = max(
            spec.run + spec.landing + 5.0, spec.deck_depth + spec.lane_width + 5.0
        )

    size0 = _draw_room_size(rng, kind_of(0), needs.get(0, 0.0))
    rooms = [new_room(0, 0.0, 0.0, size0, kind_of(0))]
    corridors: list[Corridor] = []
    taken: list[Rect] = [rooms[0].rect]

    def clear(rect: Rect, ignore: list[Rect]) -> bool:
        return all(rect.gap(o) >= GAP for o in taken if o not in ignore)

    for i in range(1, n):
        kind = kind_of(i)
        for _attempt in range(400):
            parent = rooms[int(rng.integers(len(rooms)))]
            side = SIDES[int(rng.integers(4))]
            width = _q(rng.uniform(*CORRIDOR_WIDTH))
            if i == long_room:
                length = _q(rng.uniform(20.0, CORRIDOR_LENGTH[1]))
            elif rng.random() < 0.7:
                length = _q(rng.uniform(CORRIDOR_LENGTH[0], 15.0))
            else:
                length = _q(rng.uniform(15.0, CORRIDOR_LENGTH[1]))
            size = _draw_room_size(rng, kind, needs.get(i, 0.0))
            center = _pick_center(parent, side, width, rng)
            if center is None or not _door_ok(parent, side, center, width):
                continue
            axis, u0, u1 = _corridor_from(parent, side, center, length)
            c_rect = _corridor_rect(axis, u0, u1, center, width)
            # the new room's facing side touches the corridor's far end
            probe = new_room(i, 0.0, 0.0, size, kind)
            slots = _door_slots(probe, OPPOSITE[side], width)
            if isinstance(slots, list):
                if not slots:
                    continue
                off = slots[int(rng.integers(len(slots)))]  # absolute in the probe = local
            else:
                if slots[1] < slots[0]:
                    continue
                off = _q(rng.uniform(*slots))
            a0 = center - off  # the new room's start coordinate along the side
            if side == "n":
                x0, y0 = a0, u1
            elif side == "s":
                x0, y0 = a0, u0 - size[1]
            elif side == "e":
                x0, y0 = u1, a0
            else:
                x0, y0 = u0 - size[0], a0
            r_rect = Rect(x0, y0, x0 + size[0], y0 + size[1])
            if not clear(c_rect, [parent.rect]) or not clear(r_rect, []):
                continue
            room = probe
            room.rect = r_rect
            if room.grid is not None:  # the grid was drawn for the probe at the origin
                g = room.grid
                room.grid = PillarGrid(
                    [x + x0 for x in g.xs],
                    [y + y0 for y in g.ys],
                    g.size,
                    [x + x0 for x in g.aisles_x],
                    [y + y0 for y in g.aisles_y],
                )
            cid = len(corridors)
            h_c = _q(rng.uniform(2.3, min(3.2, parent.height, room.height)))
            ends = (parent.id, i) if side in ("n", "e") else (i, parent.id)
            corr = Corridor(cid, axis, center, u0, u1, width, h_c, ends, albedo=_albedo(rng))
            if i == long_room:  # a room entered from a long corridor featureless end to end
                corr.featureless = [(u0, u1)]
                corr.fully_featureless = True
            corridors.append(corr)
            parent.doors.append(Door(side, center, width, h_c, cid))
            room.doors.append(Door(OPPOSITE[side], center, width, h_c, cid))
            rooms.append(room)
            taken += [c_rect, r_rect]
            break
        else:
            raise RuntimeError(f"seed {seed}: could not place room {i}")

    # dead-end stubs (180-degree turns in a corridor)
    n_stubs = int(rng.choice([0, 1, 1, 2]))
    for _ in range(n_stubs):
        for _attempt in range(100):
            parent = rooms[int(rng.integers(len(rooms)))]
            side = SIDES[int(rng.integers(4))]
            width = _q(rng.uniform(*CORRIDOR_WIDTH))
            length = _q(rng.uniform(5.0, 15.0))
            center = _pick_center(parent, side, width, rng)
            if center is None or not _door_ok(parent, side, center, width):
                continue
            axis, u0, u1 = _corridor_from(parent, side, center, length)
            c_rect = _corridor_rect(axis, u0, u1, center, width)
            if not clear(c_rect, [parent.rect]):
                continue
            cid = len(corridors)
            h_c = _q(rng.uniform(2.3, min(3.2, parent.height)))
            ends = (parent.id, None) if side in ("n", "e") else (None, parent.id)
            corridors.append(
                Corridor(cid, axis, center, u0, u1, width, h_c, ends, albedo=_albedo(rng))
            )
            parent.doors.append(Door(side, center, width, h_c, cid))
            taken.append(c_rect)
            break

    # featureless stretches
    for corr in corridors:
        if not corr.fully_featureless and corr.length >= 6.0 and rng.random() < 0.5:
            ln = _q(rng.uniform(4.0, min(corr.length - 1.0, 15.0)))
            a = _q(rng.uniform(corr.u0 + 0.5, corr.u1 - 0.5 - ln))
            corr.featureless = [(a, a + ln)]

    # platform rooms: the mezzanine hall is high enough for the deck and 2.5 m headroom
    for i, spec in platforms.items():
        rooms[i].platform = spec
        rooms[i].height = max(rooms[i].height, _q(spec.rise + 2.5))
    long_corridor = next((c.id for c in corridors if c.fully_featureless), None)
    return FloorPlan(int(seed), rooms, corridors, car_park, platform_room, long_corridor)
