"""Windows: glass panes in room walls that look into a closed light well behind them.

A window is a hole in a room wall (sill 0.8-1.0 m, 1-3 m wide) holding a single glass quad at
the wall's mid-thickness; behind it a light well (1.5-4 m deep, open to the sky) with its own
floor and three walls, placed only where it keeps clear of every other room and corridor. Rays
that pass the glass (most of them: ``raycast.GlassRaycaster``) see the well's walls or the sky
(no return). Glass partitions inside rooms are ``things`` of kind ``glass_partition``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from paloc.sim.mesh_builder import Builder
from paloc.sim.procedural.geometry import Rect
from paloc.sim.procedural.plan import Room
from paloc.sim.procedural.shell import WALL, Hole, side_box
from paloc.sim.procedural.things import GLASS_PREFIX


@dataclass
class Window:
    room: int
    side: str
    u0: float  # along the side (world coordinate, like door centres)
    u1: float
    sill: float
    top: float
    well: Rect
    well_height: float

    def zone(self, room: Room, depth: float = 0.8) -> Rect:
        """Plan area in front of the window (inside the room) kept free of furniture."""
        return side_box(room.rect, self.side, self.u0 - 0.2, self.u1 + 0.2, -depth, 0.0)

    def summary(self) -> dict:
        return {
            "room": self.room,
            "side": self.side,
            "width": round(self.u1 - self.u0, 3),
            "sill": round(self.sill, 3),
            "top": round(self.top, 3),
            "light_well": self.well.as_list(),
        }


def draw_windows(room: Room, keep: list[Rect], rng: np.random.Generator) -> list[Window]:
    """0-2 windows on sides of ``room`` away from its openings; ``keep`` is everything the
    light wells must clear (rooms, corridors, other wells), grown by the caller."""
    out: list[Window] = []
    if room.kind == "car_park":
        return out
    for _ in range(int(rng.choice([0, 0, 1, 1, 2]))):
        for _attempt in range(20):
            side = ("s", "e", "n", "w")[int(rng.integers(4))]
            a, b = room.rect.side_span(side)
            w = float(rng.uniform(1.0, 3.0))
            if b - a < w + 1.6:
                continue
            u0 = float(rng.uniform(a + 0.8, b - 0.8 - w))
            u1 = u0 + w
            if any(
                d.side == side and d.span[0] - 0.6 < u1 and u0 < d.span[1] + 0.6 for d in room.doors
            ):
                continue
            if any(x.side == side and x.u0 - 0.6 < u1 and u0 < x.u1 + 0.6 for x in out):
                continue
            depth = float(rng.uniform(1.5, 4.0))
            well = side_box(room.rect, side, u0 - 0.5, u1 + 0.5, WALL, WALL + depth)
            if any(well.gap(k) < 0.6 for k in keep if k != room.rect):
                continue
            sill = float(rng.uniform(0.8, 1.0))
            top = float(min(room.height - 0.3, rng.uniform(2.0, 2.5)))
            win = Window(room.id, side, u0, u1, sill, top, well, room.height + 0.2)
            keep.append(well)
            out.append(win)
            break
    return out


def window_holes(windows: list[Window]) -> dict[str, list[Hole]]:
    holes: dict[str, list[Hole]] = {}
    for w in windows:
        holes.setdefault(w.side, []).append(Hole(w.u0, w.u1, w.sill, w.top, "window"))
    return holes


def build_window(b: Builder, room: Room, w: Window, glass_albedo: float) -> None:
    """The pane (one quad, mid-wall) and the light well behind it."""
    pane = side_box(room.rect, w.side, w.u0, w.u1, WALL / 2, WALL / 2)
    if w.side in ("s", "n"):
        y = pane.y0
        corners = [(w.u0, y), (w.u1, y)]
    else:
        x = pane.x0
        corners = [(x, w.u0), (x, w.u1)]
    (x0, y0), (x1, y1) = corners
    b.quad(
        f"{GLASS_PREFIX}room{room.id}/window",
        (x0, y0, w.sill),
        (x1, y1, w.sill),
        (x1, y1, w.top),
        (x0, y0, w.top),
        glass_albedo,
    )
    well, h = w.well, w.well_height
    name = f"room{room.id}/light_well"
    b.aabb(f"{name}/floor", (well.x0, well.y0, -0.2), (well.x1, well.y1, 0.0), 0.3)
    t = WALL
    if w.side in ("s", "n"):
        outer_y = (well.y0 - t, well.y0) if w.side == "s" else (well.y1, well.y1 + t)
        b.aabb(f"{name}/wall", (well.x0 - t, outer_y[0], -0.2), (well.x1 + t, outer_y[1], h), 0.6)
        for x in ((well.x0 - t, well.x0), (well.x1, well.x1 + t)):
            b.aabb(f"{name}/wall", (x[0], well.y0, -0.2), (x[1], well.y1, h), 0.6)
    else:
        outer_x = (well.x0 - t, well.x0) if w.side == "w" else (well.x1, well.x1 + t)
        b.aabb(f"{name}/wall", (outer_x[0], well.y0 - t, -0.2), (outer_x[1], well.y1 + t, h), 0.6)
        for y in ((well.y0 - t, well.y0), (well.y1, well.y1 + t)):
            b.aabb(f"{name}/wall", (well.x0, y[0], -0.2), (well.x1, y[1], h), 0.6)
