"""The ``world`` block of a procedural sequence's ``metadata.json``: what the world holds and
when the sequence is where (intervals in seconds from the start), from a ``ProceduralWorld``.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    from paloc.sim.procedural.building import Building
    from paloc.sim.procedural.geometry import Rect
    from paloc.sim.procedural.plan import Corridor
    from paloc.sim.procedural.world import ProceduralWorld

GENERATOR = "paloc-procedural/1"


def _intervals(mask: np.ndarray, t: np.ndarray, min_len: float = 0.3) -> list[list[float]]:
    out = []
    if not mask.any():
        return out
    d = np.diff(np.concatenate([[0], mask.astype(np.int8), [0]]))
    for a, b in zip(np.flatnonzero(d == 1), np.flatnonzero(d == -1) - 1, strict=True):
        if t[b] - t[a] >= min_len:
            out.append([round(float(t[a]), 3), round(float(t[b]), 3)])
    return out


def world_metadata(world: ProceduralWorld) -> dict:
    """The ``world`` block of ``metadata.json``: rooms, corridors, platforms, glass, changes,
    people, route, motion and its checks, the map, what the LiDAR returns hit, the drawn values."""
    b, plan, cfg = world.building, world.building.plan, world.config
    t = np.arange(0.0, cfg.seconds + 1e-9, 0.01)
    _, p = world.trajectory.pose(t)
    track = _Track(t, p[:, :2])
    corridors = [_corridor(c, b.corridor_features[c.id], track) for c in plan.corridors]
    rooms = _rooms(b, track)
    return {
        "generator": GENERATOR,
        "seed": cfg.seed,
        "rooms": rooms,
        "corridors": corridors,
        "platforms": [
            {**pp.summary(), "intervals": track.inside(pp.footprint())} for pp in b.platforms
        ],
        "pillar_grid_hall": _pillar_grid(b, track),
        "long_featureless_corridor": plan.long_corridor,
        "windows": [w.summary() for w in b.windows],
        **_surfaces(world),
        "changes": _changes(b),
        "people": {"count": len(world.people), "walkers": [w.summary() for w in world.people]},
        "route": {
            "start": world.route.start,
            "length_planned": round(world.route.length, 2),
            "events": world.route.events,
            "rooms_visited": sorted({r["id"] for r in rooms if r["intervals"]}),
            "corridors_visited": sorted({c["id"] for c in corridors if c["intervals"]}),
            "distance_walked": round(float(np.linalg.norm(np.diff(p, axis=0), axis=1).sum()), 2),
        },
        "motion": _motion(world),
        "tls_stations": len(world.stations),
        "map": world.map_info,
        "lidar_returns": _lidar_returns(world),
        "drawn": {k: v for k, v in world.drawn.items() if not k.startswith("_")}
        | {"imu_grade": world.drawn["_grade"]},
    }


@dataclass(frozen=True)
class _Track:
    """Where the sequence is every 10 ms: the times and the body's plan position."""

    t: np.ndarray
    xy: np.ndarray

    def inside(self, rect: Rect) -> list[list[float]]:
        """The intervals (>= 0.3 s) the body spends inside ``rect``."""
        return _intervals(rect.contains(self.xy[:, 0], self.xy[:, 1]), self.t)


def _corridor(c: Corridor, features: dict, track: _Track) -> dict:
    """A corridor, its featureless stretches and when the sequence is in each."""
    stretches = [
        {
            "u": [round(a, 3), round(e, 3)],
            "length": round(e - a, 3),
            "rect": c.stretch_rect(a, e).as_list(),
            "intervals": track.inside(c.stretch_rect(a, e)),
        }
        for a, e in c.featureless
    ]
    return {
        "id": c.id,
        "rooms": list(c.rooms),
        "dead_end": None in c.rooms,
        "length": round(c.length, 3),
        "width": c.width,
        "height": c.height,
        "axis": c.axis,
        "rect": c.rect.as_list(),
        "fully_featureless": c.fully_featureless,
        "featureless": stretches,
        "features": features,
        "intervals": track.inside(c.rect),
    }


def _rooms(b: Building, track: _Track) -> list[dict]:
    """Every room with its size, things, doors and when the sequence is in it."""
    things_by_room: dict[int, int] = {}
    for th in b.things:
        things_by_room[th.room] = things_by_room.get(th.room, 0) + 1
    return [
        {
            "id": r.id,
            "kind": r.kind,
            "rect": r.rect.as_list(),
            "size": [round(r.rect.w, 3), round(r.rect.h, 3)],
            "height": r.height,
            "things": things_by_room.get(r.id, 0),
            "hub": [round(v, 3) for v in r.hub],
            "doors": len(r.doors),
            "platform": r.platform is not None,
            "intervals": track.inside(r.rect),
        }
        for r in b.plan.rooms
    ]


def _pillar_grid(b: Building, track: _Track) -> dict | None:
    """The car park's pillar grid and the cars in it, or None without a car park."""
    if b.plan.car_park is None:
        return None
    r = b.plan.rooms[b.plan.car_park]
    g = r.grid
    n_cars = sum(1 for th in b.things if th.room == r.id and th.kind == "car" and th.where != "map")
    return {
        "room": r.id,
        "pillars": len(g.xs) * len(g.ys),
        "pillar_size": g.size,
        "spacing": [
            round(g.xs[1] - g.xs[0], 3) if len(g.xs) > 1 else None,
            round(g.ys[1] - g.ys[0], 3) if len(g.ys) > 1 else None,
        ],
        "cars_in_world": n_cars,
        "intervals": track.inside(r.rect),
    }


def _surfaces(world: ProceduralWorld) -> dict:
    """The ``glass`` and ``black_surfaces`` blocks: the surfaces a LiDAR sees badly."""
    b = world.building
    glass_parts = [pp for pp in b.parts if pp.name.startswith("glass:")]
    black = [pp for pp in b.parts if pp.albedo <= 0.05 and not pp.name.startswith("glass:")]
    return {
        "glass": {
            "panes": len(glass_parts),
            "windows": len(b.windows),
            "partitions": sum(1 for th in b.things if th.kind == "glass_partition"),
            "area_m2": round(float(sum(_area(pp) for pp in glass_parts)), 2),
            "lidar_return_probability": world.glass_return["lidar"],
            "tls_return_probability": world.glass_return["tls"],
        },
        "black_surfaces": {
            "parts": len(black),
            "things": sum(1 for th in b.things if th.black),
            "area_m2": round(float(sum(_area(pp) for pp in black)), 2),
            "albedo_max": 0.05,
        },
    }


def _changes(b: Building) -> dict:
    """What differs between the world and the map, with every changed object."""
    return {
        **b.changes,
        "objects": [
            {
                "kind": th.kind,
                "change": th.change,
                "room": th.room,
                "xy_yaw": [round(th.x, 3), round(th.y, 3), round(th.yaw, 4)],
                "bbox": th.rect.as_list(),
                "height": round(th.size[2], 3),
            }
            for th in b.things
            if th.change is not None
        ],
    }


def _motion(world: ProceduralWorld) -> dict:
    """The designed pauses, turns and swings, how the sequence starts and ends, the checks."""
    seconds = world.config.seconds
    segs = world.motion.segments
    moving0 = bool(np.linalg.norm(world.trajectory.velocity(np.array([0.0]))[0]) > 0.05)
    v_end = np.linalg.norm(world.trajectory.velocity(np.array([seconds]))[0])
    return {
        "starts_in_motion": moving0,
        "ends_in_motion": bool(v_end > 0.05),
        "pauses_designed": [[round(s.t0, 3), round(s.t1, 3)] for s in segs if s.kind == "pause"],
        "turns_on_the_spot": [
            {"t": [round(s.t0, 3), round(s.t1, 3)], "angle_deg": round(np.degrees(s.angle), 2)}
            for s in segs
            if s.kind == "spin" and s.t0 < seconds
        ],
        "look_around_swings": [
            {"t": [round(a, 3), round(a + d, 3)], "amplitude_deg": round(np.degrees(m), 2)}
            for a, d, m in world.motion.swings
        ],
        **world.checks,
    }


def _lidar_returns(world: ProceduralWorld) -> dict:
    """What the sweeps' returns hit, and the glass the LiDAR's rays met."""
    rc = world._lidar_rc
    if rc is None:
        return {**world.returns}
    return {
        **world.returns,
        "rays_cast": rc.stats["rays"],
        "glass_pane_encounters": rc.stats["glass_in_front"],
        "glass_pane_returns": rc.stats["glass_returned"],
    }


def _area(p) -> float:
    tri = p.vertices[p.triangles]
    return float(
        0.5 * np.linalg.norm(np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]), axis=1).sum()
    )
