"""The types of a procedural world's floor plan: rooms, their doors, corridors, a car park's
pillar grid and a hall's platform.

Plan geometry only, in metres, world frame; ``layout`` draws a plan from a seed, ``shell`` and
``rooms`` turn it into meshes.
"""

from __future__ import annotations

from dataclasses import dataclass, field

from paloc.sim.procedural.geometry import Rect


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
