"""The static geometry of a procedural world: shell, corridor features, platforms, windows,
furniture and the map changes, all drawn from the seed (and the room count) alone.

Nothing here depends on the sensors, the platform or the sequence length, so overriding those
keeps the world; ``Building.scene()`` wraps the parts in the simulator's ``Scene``.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from paloc.sim.mesh_builder import Builder
from paloc.sim.procedural.corridors import corridor_features
from paloc.sim.procedural.geometry import Rect
from paloc.sim.procedural.glass import Window, build_window, draw_windows, window_holes
from paloc.sim.procedural.layout import draw_floor_plan
from paloc.sim.procedural.plan import FloorPlan
from paloc.sim.procedural.platforms import PlacedPlatform, build_platform
from paloc.sim.procedural.rooms import Furnished, furnish_room
from paloc.sim.procedural.shell import Hole, build_shell
from paloc.sim.procedural.things import GLASS_PREFIX, Thing, build_thing
from paloc.sim.scene_types import Part


@dataclass
class Building:
    seed: int
    plan: FloorPlan
    parts: list[Part]
    furnished: list[Furnished]
    windows: list[Window]
    corridor_features: dict[int, dict]
    things: list[Thing]
    glass_albedo: float
    changes: dict = field(default_factory=dict)

    @property
    def platforms(self) -> list[PlacedPlatform]:
        return [f.platform for f in self.furnished if f.platform is not None]

    def free_volumes(self) -> list[tuple[Rect, float]]:
        """(plan rectangle, ceiling z) of every free volume: rooms, corridors, light wells."""
        out = [(r.rect, r.height) for r in self.plan.rooms]
        out += [(c.rect, c.height) for c in self.plan.corridors]
        out += [(w.well, w.well_height) for w in self.windows]
        return out

    def floor_z(self, x: np.ndarray, y: np.ndarray) -> np.ndarray:
        """Height of the walking surface under (x, y): 0, or a platform's ramp/stairs/deck."""
        z = np.zeros(np.shape(x))
        for pp in self.platforms:
            z = np.maximum(z, pp.floor_fn()(x, y))
        return z

    def glass_parts(self, which: str = "world") -> list[Part]:
        return [
            p for p in self.parts if p.name.startswith(GLASS_PREFIX) and p.where in ("both", which)
        ]


def build_building(
    seed: int,
    n_rooms: int | None = None,
    changes: Callable[[Building, np.random.Generator], dict] | None = None,
) -> Building:
    """Everything static of world ``seed``; ``changes`` (see ``changes.apply_changes``) draws
    the differences between the map and the world."""
    plan = draw_floor_plan(seed, n_rooms)
    rng = np.random.default_rng([int(seed), 120])
    b = Builder()
    holes: dict[tuple[str, int], dict[str, list[Hole]]] = {}
    feats: dict[int, dict] = {}
    for corr in plan.corridors:
        h, counts = corridor_features(b, corr, rng)
        holes[("corridor", corr.id)] = h
        feats[corr.id] = counts
    keep = [r.grow(0.0) for r in plan.rects()]
    windows: list[Window] = []
    glass_albedo = float(np.round(rng.uniform(0.08, 0.2), 3))
    for room in plan.rooms:
        ws = draw_windows(room, keep, rng)
        windows += ws
        holes[("room", room.id)] = window_holes(ws)
    # furniture and platforms keep clear of the windows
    furnished = [
        furnish_room(room, rng, [w.zone(room) for w in windows if w.room == room.id])
        for room in plan.rooms
    ]
    build_shell(b, plan, holes)
    for w in windows:
        build_window(b, plan.rooms[w.room], w, glass_albedo)
    for f in furnished:
        if f.platform is not None:
            b.parts += build_platform(f.platform, albedo=float(np.round(rng.uniform(0.4, 0.7), 3)))
    things = [t for f in furnished for t in f.things]
    bld = Building(int(seed), plan, b.parts, furnished, windows, feats, things, glass_albedo)
    if changes is not None:
        bld.changes = changes(bld, np.random.default_rng([int(seed), 140]))
    for t in bld.things:
        bld.parts += build_thing(t)
    if changes is not None:
        from paloc.sim.procedural.changes import measure_changes

        bld.changes.update(measure_changes(bld))
    return bld
