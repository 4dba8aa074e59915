"""Map changes: objects added, removed and moved between the TLS survey and the recording.

The changed share is an area ratio: the *exposed* surface of the changed objects (both copies
of a moved one, since both places differ) over the exposed surface of the whole world and map
geometry (their union). A surface is exposed where it borders the building's free space, so the
outer faces of walls, faces inside other solids and the bottoms of things standing on the floor
do not count; it is measured by sampling ``SAMPLES_PER_M2`` points per square metre on every
triangle, stepping 2 cm off each side and keeping the samples with a side that is inside a free
volume (room, corridor, light well) and outside every solid (ray parity). Glass is left out.

``apply_changes`` draws a target share in [7, 13] % and picks changes until the estimate reaches
it; the share that is reported is measured again on the final geometry.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from paloc.sim.procedural.geometry import Rect
from paloc.sim.procedural.things import GLASS_PREFIX, Thing, build_thing, draw_thing
from paloc.sim.scene_types import Part

if TYPE_CHECKING:
    from paloc.sim.procedural.building import Building

SAMPLES_PER_M2 = 12.0
TARGET_SHARE = (0.07, 0.13)
PARITY_DIR = np.array([0.3977, 0.5167, 0.7583]) / np.linalg.norm([0.3977, 0.5167, 0.7583])
ADD_KINDS = ("crate", "boxes", "cabinet", "shelf", "partition", "pallet", "container")


def exposed_area(parts: list[Part], volumes: list[tuple[Rect, float]], seed: int) -> np.ndarray:
    """Exposed area (m^2) of each part, estimated by sampling (see the module docstring)."""
    import open3d as o3d

    rng = np.random.default_rng([int(seed), 141])
    solid = [p for p in parts if not p.name.startswith(GLASS_PREFIX)]
    scene = o3d.t.geometry.RaycastingScene()
    for p in solid:
        scene.add_triangles(
            o3d.core.Tensor(np.ascontiguousarray(p.vertices, dtype=np.float32)),
            o3d.core.Tensor(np.ascontiguousarray(p.triangles, dtype=np.uint32)),
        )
    pts, nrm, owner = [], [], []
    for i, p in enumerate(parts):
        if p.name.startswith(GLASS_PREFIX):
            continue
        tri = p.vertices[p.triangles]
        cr = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
        area = 0.5 * np.linalg.norm(cr, axis=1)
        n = np.floor(area * SAMPLES_PER_M2 + rng.random(len(area))).astype(np.int64)
        if n.sum() == 0:
            continue
        k = np.repeat(np.arange(len(tri)), n)
        r1, r2 = rng.random(len(k)), rng.random(len(k))
        flip = r1 + r2 > 1
        r1, r2 = np.where(flip, 1 - r1, r1), np.where(flip, 1 - r2, r2)
        t = tri[k]
        pts.append(t[:, 0] + r1[:, None] * (t[:, 1] - t[:, 0]) + r2[:, None] * (t[:, 2] - t[:, 0]))
        nn = cr[k] / np.maximum(2 * area[k], 1e-12)[:, None]
        nrm.append(nn)
        owner.append(np.full(len(k), i))
    out = np.zeros(len(parts))
    if not pts:
        return out
    P, N, O = np.vstack(pts), np.vstack(nrm), np.concatenate(owner)
    exposed = np.zeros(len(P), dtype=bool)
    for sgn in (1.0, -1.0):
        q = P + sgn * 0.02 * N
        free = np.zeros(len(q), dtype=bool)
        for rect, zmax in volumes:
            free |= rect.contains(q[:, 0], q[:, 1]) & (q[:, 2] > 0.0) & (q[:, 2] < zmax)
        idx = np.flatnonzero(free & ~exposed)
        if len(idx):
            rays = np.empty((len(idx), 6), dtype=np.float32)
            rays[:, :3] = q[idx]
            rays[:, 3:] = PARITY_DIR
            cnt = scene.count_intersections(o3d.core.Tensor(rays)).numpy()
            exposed[idx[cnt % 2 == 0]] = True
    np.add.at(out, O[exposed], 1.0 / SAMPLES_PER_M2)
    return out


def _outer_area(t: Thing) -> float:
    """Surface of a thing without the face it stands on (an estimate of its exposed area)."""
    parts = build_thing(t)
    total = 0.0
    for p in parts:
        tri = p.vertices[p.triangles]
        total += (
            0.5
            * np.linalg.norm(np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]), axis=1).sum()
        )
    return max(0.0, total - t.size[0] * t.size[1])


def apply_changes(bld: Building, rng: np.random.Generator) -> dict:
    """Draw removed, moved and added things until the estimated changed share reaches the
    drawn target; mutates ``bld.things`` (records only, the parts are built later)."""
    base_parts = list(bld.parts)
    thing_parts: list[tuple[Thing, list[Part]]] = []
    for t in bld.things:
        ps = build_thing(t)
        thing_parts.append((t, ps))
        base_parts += ps
    area = exposed_area(base_parts, bld.free_volumes(), bld.seed)
    total = float(area.sum())
    part_area = dict(zip((id(p) for p in base_parts), area, strict=True))
    exp = {id(t): float(sum(part_area[id(p)] for p in ps)) for t, ps in thing_parts}
    target = float(rng.uniform(*TARGET_SHARE))
    spaces = {f.room.id: f for f in bld.furnished}
    movable = [t for t in bld.things if t.movable and exp[id(t)] > 0.2]
    order = rng.permutation(len(movable))
    changed = 0.0
    counts = {"added": 0, "removed": 0, "moved": 0}
    new: list[Thing] = []
    i = 0
    for _ in range(2000):
        if changed >= target * total:
            break
        action = str(rng.choice(["remove", "move", "add"], p=[0.35, 0.3, 0.35]))
        if action in ("remove", "move") and i < len(order):
            t = movable[int(order[i])]
            i += 1
            if action == "remove":
                t.where, t.change = "map", "removed"
                changed += exp[id(t)]
                counts["removed"] += 1
                continue
            fur = spaces[t.room]
            copy = t.at(t.x, t.y, t.yaw, "world", "moved_to")
            if fur.room.kind == "car_park" and fur.bays:
                x, y, yaw = fur.bays.pop(int(rng.integers(len(fur.bays))))
                copy.x, copy.y, copy.yaw = x, y, yaw
                ok = fur.space.fits(copy.rect, gap=0.05)
                if ok:
                    fur.space.taken.append(copy.rect)
            else:
                ok = fur.space.place(
                    copy, rng, against_wall=t.kind in ("shelf", "cabinet", "black_panel")
                )
            if ok:
                t.where, t.change = "map", "moved_from"
                copy.room = t.room
                new.append(copy)
                changed += 2 * exp[id(t)]
                counts["moved"] += 1
            continue
        # add something new, in a random room
        fur = bld.furnished[int(rng.integers(len(bld.furnished)))]
        room = fur.room
        if room.kind == "car_park" and fur.car is not None and fur.bays:
            x, y, yaw = fur.bays.pop(int(rng.integers(len(fur.bays))))
            t = fur.car.at(x, y, yaw, "world", "added")
            t.room = room.id
            if not fur.space.fits(t.rect, gap=0.05):
                continue
            fur.space.taken.append(t.rect)
        else:
            kinds = [k for k in ADD_KINDS if k != "container" or min(room.rect.w, room.rect.h) > 12]
            t = draw_thing(str(rng.choice(kinds)), rng, room.height)
            t.where, t.change = "world", "added"
            if not fur.space.place(t, rng, against_wall=t.kind in ("shelf", "cabinet")):
                continue
        new.append(t)
        changed += _outer_area(t)
        total += _outer_area(t)
        counts["added"] += 1
    bld.things += new
    return {
        "target_share": round(target, 4),
        "estimated_share": round(float(changed / total), 4),
        **counts,
    }


def measure_changes(bld: Building) -> dict:
    """Exposed changed and total area on the final geometry (world and map parts)."""
    area = exposed_area(bld.parts, bld.free_volumes(), bld.seed)
    total = float(area.sum())
    changed = float(sum(a for p, a in zip(bld.parts, area, strict=True) if p.where != "both"))
    return {
        "changed_area_m2": round(changed, 2),
        "total_exposed_area_m2": round(total, 2),
        "changed_surface_share": round(changed / total, 4) if total else 0.0,
    }
