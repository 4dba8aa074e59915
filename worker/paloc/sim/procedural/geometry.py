"""Small 2-D helpers of the floor plan: rectangles, interval arithmetic, wall frames.

Everything in a procedural world is axis-aligned in plan (rooms, corridors, wall pieces), so
rectangles and 1-D intervals along a wall are all the geometry the layout needs.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from paloc.sim.scene_types import Part

SIDES = ("s", "e", "n", "w")
OPPOSITE = {"s": "n", "n": "s", "e": "w", "w": "e"}


@dataclass(frozen=True)
class Rect:
    """Axis-aligned rectangle in plan, x0 < x1, y0 < y1 (metres)."""

    x0: float
    y0: float
    x1: float
    y1: float

    @property
    def w(self) -> float:
        return self.x1 - self.x0

    @property
    def h(self) -> float:
        return self.y1 - self.y0

    @property
    def center(self) -> tuple[float, float]:
        return ((self.x0 + self.x1) / 2, (self.y0 + self.y1) / 2)

    @property
    def area(self) -> float:
        return self.w * self.h

    def gap(self, o: Rect) -> float:
        """Chebyshev distance between the rectangles (0 when they touch or overlap)."""
        dx = max(0.0, o.x0 - self.x1, self.x0 - o.x1)
        dy = max(0.0, o.y0 - self.y1, self.y0 - o.y1)
        return max(dx, dy)

    def overlaps(self, o: Rect, margin: float = 0.0) -> bool:
        return (
            self.x0 < o.x1 + margin
            and o.x0 < self.x1 + margin
            and self.y0 < o.y1 + margin
            and o.y0 < self.y1 + margin
        )

    def grow(self, d: float) -> Rect:
        return Rect(self.x0 - d, self.y0 - d, self.x1 + d, self.y1 + d)

    def inside(self, o: Rect, tol: float = 1e-9) -> bool:
        """This rectangle lies within ``o``."""
        return (
            self.x0 >= o.x0 - tol
            and self.y0 >= o.y0 - tol
            and self.x1 <= o.x1 + tol
            and self.y1 <= o.y1 + tol
        )

    def contains(self, x: np.ndarray, y: np.ndarray, margin: float = 0.0) -> np.ndarray:
        return (
            (x >= self.x0 + margin)
            & (x <= self.x1 - margin)
            & (y >= self.y0 + margin)
            & (y <= self.y1 - margin)
        )

    def side_line(self, side: str) -> float:
        return {"s": self.y0, "n": self.y1, "w": self.x0, "e": self.x1}[side]

    def side_span(self, side: str) -> tuple[float, float]:
        return (self.x0, self.x1) if side in ("s", "n") else (self.y0, self.y1)

    def as_list(self) -> list[list[float]]:
        return [[round(self.x0, 4), round(self.y0, 4)], [round(self.x1, 4), round(self.y1, 4)]]


def segment_rect(p: tuple[float, float], q: tuple[float, float], half: float) -> Rect:
    """The rectangle around an axis-aligned segment p-q, grown by ``half`` on every side."""
    return Rect(
        min(p[0], q[0]) - half,
        min(p[1], q[1]) - half,
        max(p[0], q[0]) + half,
        max(p[1], q[1]) + half,
    )


def subtract(a: float, b: float, holes: list[tuple[float, float]]) -> list[tuple[float, float]]:
    """The parts of [a, b] not covered by any hole interval (pieces shorter than 1 mm dropped)."""
    out = []
    cur = a
    for h0, h1 in sorted(holes):
        if h1 <= cur or h0 >= b:
            continue
        if h0 > cur:
            out.append((cur, h0))
        cur = max(cur, h1)
    if cur < b:
        out.append((cur, b))
    return [(x, y) for x, y in out if y - x > 1e-3]


def footprint(x: float, y: float, sx: float, sy: float, yaw: float) -> Rect:
    """Plan bounding box of an sx x sy rectangle centred at (x, y), rotated by yaw."""
    c, s = abs(np.cos(yaw)), abs(np.sin(yaw))
    hx, hy = (sx * c + sy * s) / 2, (sx * s + sy * c) / 2
    return Rect(x - hx, y - hy, x + hx, y + hy)


@dataclass(frozen=True)
class WallFrame:
    """Local frame of a room side: u runs along the wall, v points into the room, z is up.

    ``origin`` is the side's start corner; (u, v) -> world is a rotation by ``yaw`` (u x v = z).
    """

    origin: tuple[float, float]
    yaw: float
    length: float

    @staticmethod
    def of(rect: Rect, side: str) -> WallFrame:
        if side == "s":
            return WallFrame((rect.x0, rect.y0), 0.0, rect.w)
        if side == "n":
            return WallFrame((rect.x1, rect.y1), np.pi, rect.w)
        if side == "e":
            return WallFrame((rect.x1, rect.y0), np.pi / 2, rect.h)
        return WallFrame((rect.x0, rect.y1), -np.pi / 2, rect.h)

    def _axes(self) -> tuple[np.ndarray, np.ndarray]:
        # exact unit axes for multiples of 90 degrees (no 6e-17 residues)
        c, s = np.round(np.cos(self.yaw), 12), np.round(np.sin(self.yaw), 12)
        return np.array([c, s]), np.array([-s, c])

    def point(self, u: float, v: float) -> tuple[float, float]:
        eu, ev = self._axes()
        p = np.asarray(self.origin) + u * eu + v * ev
        return (float(p[0]), float(p[1]))

    def apply(self, parts: list[Part]) -> list[Part]:
        """Move parts built in this frame (x = u, y = v) into the world, in place."""
        eu, ev = self._axes()
        for p in parts:
            v = p.vertices
            xy = np.asarray(self.origin) + v[:, :1] * eu + v[:, 1:2] * ev
            p.vertices = np.column_stack([xy, v[:, 2]])
        return parts

    def rect(self, u0: float, u1: float, v0: float, v1: float) -> Rect:
        a, b = self.point(u0, v0), self.point(u1, v1)
        return Rect(min(a[0], b[0]), min(a[1], b[1]), max(a[0], b[0]), max(a[1], b[1]))
