"""Furniture and other objects of a procedural world, as re-buildable records.

A ``Thing`` is a kind, its drawn parameters and a pose; ``build_thing`` turns it into parts
with the existing ``Builder`` primitives. Keeping the record (not only the mesh) is what lets
the change module move an object (the same thing built again elsewhere, ``where="world"``,
the original kept for the map) and lets the metadata list what changed.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from paloc.sim.mesh_builder import Builder
from paloc.sim.procedural.geometry import Rect, footprint
from paloc.sim.scene_types import Part

BLACK_ALBEDO = (0.02, 0.05)
GLASS_PREFIX = "glass:"


@dataclass
class Thing:
    kind: str
    room: int  # -1 for corridors
    x: float
    y: float
    yaw: float
    size: tuple[float, float, float]  # footprint x, y (in the thing's frame) and height
    params: dict = field(default_factory=dict)
    z0: float = 0.0
    albedo: float = 0.5
    where: str = "both"
    change: str | None = None  # "added", "removed", "moved_from", "moved_to"
    parts: list[Part] = field(default_factory=list)
    movable: bool = True

    @property
    def rect(self) -> Rect:
        return footprint(self.x, self.y, self.size[0], self.size[1], self.yaw)

    @property
    def black(self) -> bool:
        return self.albedo <= BLACK_ALBEDO[1]

    def at(self, x: float, y: float, yaw: float, where: str, change: str) -> Thing:
        return Thing(
            self.kind,
            self.room,
            x,
            y,
            yaw,
            self.size,
            dict(self.params),
            self.z0,
            self.albedo,
            where,
            change,
            [],
            self.movable,
        )


def _local(b: Builder, t: Thing, name: str, cx: float, cy: float, cz: float, size, albedo):
    """A box at (cx, cy, cz) in the thing's frame."""
    c, s = np.cos(t.yaw), np.sin(t.yaw)
    x = t.x + c * cx - s * cy
    y = t.y + s * cx + c * cy
    b.box(name, (x, y, t.z0 + cz), size, yaw=t.yaw, albedo=albedo)


def build_thing(t: Thing) -> list[Part]:
    """The parts of ``t`` (named ``<kind>``; glass panes ``glass:<kind>``)."""
    b = Builder()
    sx, sy, sz = t.size
    a = t.albedo
    n = t.kind
    if n == "table":
        b.table(n, (t.x, t.y), size=(sx, sy), height=sz, yaw=t.yaw, albedo=a)
    elif n == "shelf":  # open shelving: sides, back, boards
        k = int(t.params.get("boards", 4))
        _local(b, t, n, 0, sy / 2 - 0.01, sz / 2, (sx, 0.02, sz), a)
        for sgn in (-1, 1):
            _local(b, t, n, sgn * (sx / 2 - 0.01), 0, sz / 2, (0.02, sy, sz), a)
        for i in range(k):
            z = 0.05 + i * (sz - 0.1) / max(1, k - 1)
            _local(b, t, n, 0, 0, z, (sx - 0.04, sy, 0.025), a)
        for i, (bx, bw) in enumerate(t.params.get("load", [])):
            z = 0.05 + (i % k) * (sz - 0.1) / max(1, k - 1) + 0.0125
            _local(b, t, n, bx, 0.0, z + bw / 2, (bw, sy * 0.8, bw), t.params.get("load_albedo", a))
    elif n in ("cabinet", "crate", "container", "black_panel", "partition", "pillar_box"):
        _local(b, t, n, 0, 0, sz / 2, (sx, sy, sz), a)
    elif n == "boxes":  # a stack of boxes
        z = 0.0
        for w, h, dyaw in t.params["stack"]:
            b.box(n, (t.x, t.y, t.z0 + z + h / 2), (w, w * 0.8, h), yaw=t.yaw + dyaw, albedo=a)
            z += h
    elif n == "chair":
        _local(b, t, n, 0, 0, 0.23, (sx, sy, 0.06), a)
        _local(b, t, n, 0, sy / 2 - 0.03, 0.65, (sx, 0.06, 0.5), a)
        for ox in (-1, 1):
            for oy in (-1, 1):
                _local(
                    b,
                    t,
                    n,
                    ox * (sx / 2 - 0.03),
                    oy * (sy / 2 - 0.03),
                    0.11,
                    (0.04, 0.04, 0.22),
                    0.3,
                )
    elif n == "pillar_round":
        b.cylinder(n, (t.x, t.y, t.z0), sx / 2, sz, n=16, albedo=a)
    elif n == "car":  # body, cabin, wheels: every car of a world is the same model
        _local(b, t, n, 0, 0, 0.25 + 0.375, (sx, sy, 0.75), a)
        _local(b, t, n, -0.2, 0, 1.0 + 0.25, (sx * 0.53, sy * 0.9, 0.5), t.params["glass_albedo"])
        for ox in (-1, 1):
            for oy in (-1, 1):
                _local(
                    b,
                    t,
                    n,
                    ox * (sx / 2 - 0.75),
                    oy * (sy / 2 - 0.12),
                    0.3,
                    (0.62, 0.22, 0.6),
                    0.05,
                )
    elif n == "pallet":
        _local(b, t, n, 0, 0, 0.075, (sx, sy, 0.15), 0.45)
        _local(b, t, n, 0, 0, 0.15 + (sz - 0.15) / 2, (sx * 0.95, sy * 0.95, sz - 0.15), a)
    elif n == "glass_partition":  # a pane in a thin frame
        c, s = np.cos(t.yaw), np.sin(t.yaw)
        hx = sx / 2
        p0 = (t.x - c * hx, t.y - s * hx)
        p1 = (t.x + c * hx, t.y + s * hx)
        z0, z1 = t.z0 + 0.1, t.z0 + sz - 0.05
        b.quad(GLASS_PREFIX + n, (*p0, z0), (*p1, z0), (*p1, z1), (*p0, z1), albedo=a)
        f = t.params["frame_albedo"]
        _local(b, t, n + "_frame", 0, 0, 0.05, (sx, 0.08, 0.1), f)
        _local(b, t, n + "_frame", 0, 0, sz - 0.025, (sx, 0.06, 0.05), f)
        for ox in (-1, 1):
            _local(b, t, n + "_frame", ox * (hx + 0.03), 0, sz / 2, (0.06, 0.08, sz), f)
    else:
        raise KeyError(f"unknown thing kind {n!r}")
    for p in b.parts:
        p.where = t.where
    t.parts = b.parts
    return b.parts


# --------------------------------------------------------------------------------------------
# drawing the parameters of a thing
# --------------------------------------------------------------------------------------------
def _albedo(rng: np.random.Generator, lo: float = 0.25, hi: float = 0.85, black: float = 0.12):
    if rng.random() < black:
        return float(np.round(rng.uniform(*BLACK_ALBEDO), 3))
    return float(np.round(rng.uniform(lo, hi), 3))


def draw_thing(kind: str, rng: np.random.Generator, room_height: float) -> Thing:
    """A thing of ``kind`` with drawn size and albedo, at the origin (placed later)."""
    params: dict = {}
    movable = True
    if kind == "table":
        size = (rng.uniform(1.2, 2.0), rng.uniform(0.6, 1.0), rng.uniform(0.72, 0.78))
        a = _albedo(rng, 0.4, 0.8, 0.05)
    elif kind == "shelf":
        size, params, a = _draw_shelf(rng, room_height)
    elif kind == "cabinet":
        size = (rng.uniform(0.8, 1.6), rng.uniform(0.45, 0.8), rng.uniform(0.9, 2.0))
        a = _albedo(rng, 0.3, 0.8, 0.2)
    elif kind == "crate":
        w = rng.uniform(0.8, 1.4)
        size = (w, rng.uniform(0.8, 1.4), rng.uniform(0.8, 1.8))
        a = _albedo(rng, 0.3, 0.7, 0.1)
    elif kind == "container":  # site hut / shipping container, added in large rooms
        size = (
            rng.uniform(4.5, 6.1),
            rng.uniform(2.2, 2.5),
            min(rng.uniform(2.3, 2.6), room_height - 0.3),
        )
        a = _albedo(rng, 0.3, 0.7, 0.1)
    elif kind == "boxes":
        size, params, a = _draw_boxes(rng)
    elif kind == "chair":
        size = (0.5, 0.5, 0.9)
        a = _albedo(rng, 0.2, 0.6, 0.15)
    elif kind == "pillar_box":
        w = rng.uniform(0.4, 0.8)
        size = (w, w, room_height)
        a, movable = _albedo(rng, 0.5, 0.8, 0.0), False
    elif kind == "pillar_round":
        d = rng.uniform(0.35, 0.7)
        size = (d, d, room_height)
        a, movable = _albedo(rng, 0.5, 0.8, 0.0), False
    elif kind == "partition":
        size = (
            rng.uniform(2.0, 5.0),
            rng.uniform(0.08, 0.12),
            min(rng.uniform(1.5, 2.6), room_height - 0.2),
        )
        a = _albedo(rng, 0.4, 0.85, 0.1)
    elif kind == "glass_partition":
        size = (rng.uniform(1.5, 4.0), 0.08, min(rng.uniform(2.0, 2.8), room_height - 0.1))
        params = {"frame_albedo": _albedo(rng, 0.3, 0.8, 0.2)}
        a = float(np.round(rng.uniform(0.08, 0.2), 3))
    elif kind == "black_panel":  # a black screen / board on a wall
        size = (rng.uniform(1.5, 4.0), 0.05, rng.uniform(1.0, 2.2))
        a = float(np.round(rng.uniform(*BLACK_ALBEDO), 3))
        params = {"z0": float(rng.uniform(0.2, 0.9))}
    elif kind == "pallet":
        size = (1.2, 0.8, rng.uniform(0.4, 1.6))
        a = _albedo(rng, 0.3, 0.8, 0.1)
    else:
        raise KeyError(kind)
    t = Thing(
        kind, -1, 0.0, 0.0, 0.0, tuple(float(v) for v in size), params, 0.0, a, movable=movable
    )
    if kind == "black_panel":
        t.z0 = params["z0"]
    return t


def _draw_shelf(
    rng: np.random.Generator, room_height: float
) -> tuple[tuple[float, float, float], dict, float]:
    """Size, boards and the boxes loaded on them, and albedo of an open shelf."""
    sx, sy, sz = rng.uniform(0.8, 2.5), rng.uniform(0.35, 0.6), rng.uniform(1.6, 2.4)
    size = (sx, sy, min(sz, room_height - 0.3))
    k = int(rng.integers(3, 6))
    load = []
    for _ in range(int(rng.integers(0, 2 * k))):
        bw = rng.uniform(0.15, 0.35)
        load.append((float(rng.uniform(-sx / 2 + bw, sx / 2 - bw)), float(bw)))
    params = {"boards": k, "load": load, "load_albedo": _albedo(rng)}
    return size, params, _albedo(rng, 0.3, 0.8, 0.08)


def _draw_boxes(rng: np.random.Generator) -> tuple[tuple[float, float, float], dict, float]:
    """A stack of 1-4 boxes (width, height, yaw offset each): its bounding size and albedo."""
    stack = []
    for _ in range(int(rng.integers(1, 5))):
        stack.append(
            (
                float(rng.uniform(0.3, 0.9)),
                float(rng.uniform(0.25, 0.6)),
                float(rng.uniform(-0.15, 0.15)),
            )
        )
    w = max(s[0] for s in stack) * 1.25
    size = (w, w, sum(s[1] for s in stack))
    return size, {"stack": stack}, _albedo(rng, 0.35, 0.75, 0.1)


def car_model(rng: np.random.Generator) -> Thing:
    """The world's one car model (repeated identically in the car park)."""
    size = (float(rng.uniform(4.3, 4.8)), float(rng.uniform(1.75, 1.9)), 1.5)
    a = _albedo(rng, 0.3, 0.8, 0.2)
    return Thing("car", -1, 0.0, 0.0, 0.0, size, {"glass_albedo": 0.1}, 0.0, a)
