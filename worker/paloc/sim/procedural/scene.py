"""A procedural world as a ``Scene``: the building's parts, the route as the scene path, the TLS
stations, one moved object for the map-change checks, and the regions the motion design
reads (room, corridor, neither).
"""

from __future__ import annotations

import numpy as np

from paloc.sim.procedural.building import Building
from paloc.sim.procedural.route import Route
from paloc.sim.scene_types import Scene
from paloc.sim.walk_path import PathSpec


def region_fn(bld: Building):
    plan = bld.plan

    def region(x: np.ndarray, y: np.ndarray) -> np.ndarray:
        out = np.full(np.shape(x), "", dtype=object)
        for r in plan.rooms:
            out = np.where(r.rect.contains(x, y, 1.5), "room", out)
        for pp in bld.platforms:
            out = np.where(pp.footprint(1.0).contains(x, y), "", out)
        for c in plan.corridors:
            inner = c.stretch_rect(c.u0 + 2.0, c.u1 - 2.0) if c.length > 4.0 else None
            if inner is not None:
                out = np.where(inner.contains(x, y, 0.0), "corridor", out)
        return out

    return region


def make_scene(bld: Building, route: Route | None, stations: list) -> Scene:
    wp = np.array([(v.x, v.y) for v in route.vertices]) if route else np.zeros((3, 2))
    return Scene(
        name="procedural",
        description=f"procedural world {bld.seed}: {len(bld.plan.rooms)} rooms, "
        f"{len(bld.plan.corridors)} corridors (open route: scene.path holds its vertices)",
        parts=bld.parts,
        path=PathSpec(waypoints=wp, anchor=(float(wp[0, 0]), float(wp[0, 1]))),
        tls_stations=stations,
        tls_step_deg=0.0,
        moved=first_moved(bld),
        extra={"building": bld},
    )


def first_moved(bld: Building) -> dict:
    src = next((t for t in bld.things if t.change == "moved_from"), None)
    dst = next(
        (
            t
            for t in bld.things
            if t.change == "moved_to"
            and src is not None
            and t.kind == src.kind
            and t.room == src.room
        ),
        None,
    )
    if src is None or dst is None:
        return {}
    return {
        "name": src.kind,
        "size": [float(v) for v in src.size],
        "world": {
            "xy_yaw": [dst.x, dst.y, dst.yaw],
            "bbox": [[*dst.rect.as_list()[0], 0.0], [*dst.rect.as_list()[1], dst.size[2]]],
        },
        "map": {
            "xy_yaw": [src.x, src.y, src.yaw],
            "bbox": [[*src.rect.as_list()[0], 0.0], [*src.rect.as_list()[1], src.size[2]]],
        },
        "note": "one of the moved objects; metadata.world.changes lists them all",
    }
