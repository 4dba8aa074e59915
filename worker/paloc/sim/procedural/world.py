"""A whole procedural world for ``simulate_sequence``: building, route, motion, people, sensors.

``prepare_procedural(config)`` resolves the config (every value the user did not set comes from
the seed, see ``sensors``), builds the static world (``building``: depends on the seed and the
room count only), plans a route long enough for the sequence, designs the motion and its exact
spline, checks it (clearance, speeds, yaw rates), draws the people, and places the TLS
stations. The returned ``ProceduralWorld`` gives ``simulate_sequence`` the scene, trajectory,
the LiDAR raycaster (glass and people), the map builder, and the ``world`` metadata block.
Streams: [seed, 100] plan, 110 sensors, 120 furniture, 130 glass probabilities, 140 changes,
141 area sampling, 200 route and motion, 300 people, 400 TLS stations, 401 map size, 7 / 8
glass pass-through in the LiDAR / TLS. Only 200 and 300 depend on more than the seed.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np

from paloc.sim.gait import PLATFORMS
from paloc.sim.procedural.building import Building, build_building
from paloc.sim.procedural.changes import apply_changes
from paloc.sim.procedural.motion import MotionLimits, PausePlan, RouteMotion, design_route_motion
from paloc.sim.procedural.path import OpenPath
from paloc.sim.procedural.people import Walker, draw_people
from paloc.sim.procedural.raycast import WorldRaycaster
from paloc.sim.procedural.route import Route, plan_route
from paloc.sim.procedural.sensors import cruise_speed, draw_sensors
from paloc.sim.procedural.tls import build_map, place_stations
from paloc.sim.raycaster import Raycaster
from paloc.sim.scene_types import Scene
from paloc.sim.trajectory import SplineTrajectory
from paloc.sim.walk_path import PathSpec

if TYPE_CHECKING:
    from paloc.sim.lidar import Sweep
    from paloc.sim.sim_config import SimConfig

GENERATOR = "paloc-procedural/1"
SENSOR_FIELDS = (
    "lidar",
    "platform",
    "seconds",
    "imu_rate",
    "acc_noise_density",
    "gyro_noise_density",
    "acc_bias_rw",
    "gyro_bias_rw",
    "acc_bias_sigma",
    "gyro_bias_sigma",
    "range_noise",
    "dropout",
    "extrinsic_xyz",
    "extrinsic_rpy_deg",
)
CLEARANCE = 0.3
PAUSE_PAD = 0.1  # s designed on top of a drawn pause (the spline is exactly still a bit less)


def resolve_config(config: SimConfig) -> tuple[SimConfig, dict]:
    """The config with every value the user left unset drawn from the seed."""
    drawn = draw_sensors(config.seed)
    given = config.model_fields_set
    upd = {k: drawn[k] for k in SENSOR_FIELDS if k not in given}
    lidar = upd.get("lidar", config.lidar)
    if "columns" not in given:
        upd["columns"] = (
            (512 if lidar == "os1-128" else drawn["_columns"]) if lidar.startswith("os1") else None
        )
    if "speed" not in given:
        upd["speed"] = cruise_speed(upd.get("platform", config.platform), drawn["_speed_u"])
    return config.model_copy(update=upd), drawn


def _limits(platform: str, speed: float, rng: np.random.Generator) -> tuple[MotionLimits, float]:
    if platform == "handheld":
        lim = MotionLimits(
            speed,
            1.2,
            1.5,
            np.deg2rad(rng.uniform(150, 230)),
            np.deg2rad(245.0),
            np.deg2rad(rng.uniform(120, 230)),
            0.6,
            True,
        )
        return lim, float(rng.uniform(0.5, 3.0))
    lim = MotionLimits(
        speed,
        1.0,
        1.0,
        np.deg2rad(rng.uniform(45, 80)),
        np.deg2rad(90.0),
        np.deg2rad(rng.uniform(45, 90)),
        0.35,
        False,
    )
    return lim, 0.0


def _pause_plan(seconds: float, rng: np.random.Generator) -> PausePlan:
    def dur() -> float:
        return float(np.round(rng.uniform(1.0, 8.0), 2))

    in_motion = bool(rng.random() < 0.3)
    start = None if in_motion else dur() + PAUSE_PAD
    preroll = float(rng.uniform(2.5, 5.0)) if in_motion else 0.0
    n_mid = int(min(4, 1 + rng.poisson(seconds / 60.0)))
    kinds = ["corridor"] + [str(rng.choice(["corridor", "room", "any"])) for _ in range(n_mid - 1)]
    times = np.sort(rng.uniform(0.1, 0.8, n_mid)) * seconds
    middle = [(k, dur() + PAUSE_PAD, float(t)) for k, t in zip(kinds, times, strict=True)]
    end = dur() + PAUSE_PAD if rng.random() < 0.7 else None
    return PausePlan(start, preroll, middle, end)


def _intervals(mask: np.ndarray, t: np.ndarray, min_len: float = 0.3) -> list[list[float]]:
    out = []
    if not mask.any():
        return out
    d = np.diff(np.concatenate([[0], mask.astype(np.int8), [0]]))
    for a, b in zip(np.flatnonzero(d == 1), np.flatnonzero(d == -1) - 1, strict=True):
        if t[b] - t[a] >= min_len:
            out.append([round(float(t[a]), 3), round(float(t[b]), 3)])
    return out


@dataclass
class ProceduralWorld:
    config: SimConfig
    drawn: dict
    building: Building
    scene: Scene
    route: Route
    motion: RouteMotion
    trajectory: SplineTrajectory
    people: list[Walker]
    stations: list[tuple[float, float, float]]
    glass_return: dict
    checks: dict
    map_target: int
    map_info: dict = field(default_factory=dict)
    returns: dict = field(default_factory=dict)
    _lidar_rc: WorldRaycaster | None = None

    # -- for simulate_sequence ----------------------------------------------------------------
    def lidar_raycaster(self) -> WorldRaycaster:
        self._lidar_rc = WorldRaycaster(
            self.scene,
            "world",
            self.glass_return["lidar"],
            self.config.seed,
            stream=7,
            people=self.people,
        )
        return self._lidar_rc

    def build_map(self, sigma: float, progress=None) -> np.ndarray:
        cfg = self.config
        given = cfg.model_fields_set
        pts, info = build_map(
            self.building,
            self.scene,
            self.stations,
            sigma,
            cfg.seed,
            self.glass_return["tls"],
            self.map_target,
            resolution=cfg.map_resolution if "map_resolution" in given else None,
            step_deg=cfg.tls_step_deg,
            progress=progress,
        )
        self.map_info = info
        self.config = cfg.model_copy(
            update={"map_resolution": info["resolution"], "tls_step_deg": info["tls_step_deg"]}
        )
        return pts

    def observe(self, sweep: Sweep) -> None:
        """Count what the sweep's returns hit (people, glass, changed and black surfaces)."""
        rc = self._lidar_rc
        if rc is None or sweep.geometry is None:
            return
        g = sweep.geometry[sweep.valid]
        r = self.returns
        if not r:
            kinds = np.zeros(len(rc.names) + 1, dtype=np.int8)  # 1 glass 2 person 3 changed 4 black
            for i, p in enumerate(rc.parts):
                if p.name.startswith("glass:"):
                    kinds[i] = 1
                elif p.where != "both":
                    kinds[i] = 3
                elif p.albedo <= 0.05:
                    kinds[i] = 4
            kinds[rc.first_person : len(rc.names)] = 2
            self._kinds = kinds
            r.update(
                {
                    "returns": 0,
                    "glass": 0,
                    "people": 0,
                    "changed": 0,
                    "black": 0,
                    "scans_with_people": 0,
                    "black_rays": 0,
                }
            )
        k = self._kinds[g]
        r["returns"] += len(g)
        r["glass"] += int((k == 1).sum())
        r["people"] += int((k == 2).sum())
        r["changed"] += int((k == 3).sum())
        r["black"] += int((k == 4).sum())
        r["scans_with_people"] += int((k == 2).any())
        r["black_rays"] += int((self._kinds[sweep.geometry] == 4).sum())

    # -- metadata ------------------------------------------------------------------------------
    def metadata(self) -> dict:
        b, plan, cfg = self.building, self.building.plan, self.config
        t = np.arange(0.0, cfg.seconds + 1e-9, 0.01)
        _, p = self.trajectory.pose(t)
        xy = p[:, :2]
        corridors = []
        for c in plan.corridors:
            inside = c.rect.contains(xy[:, 0], xy[:, 1])
            stretches = []
            for a, e in c.featureless:
                m = c.stretch_rect(a, e).contains(xy[:, 0], xy[:, 1])
                stretches.append(
                    {
                        "u": [round(a, 3), round(e, 3)],
                        "length": round(e - a, 3),
                        "rect": c.stretch_rect(a, e).as_list(),
                        "intervals": _intervals(m, t),
                    }
                )
            corridors.append(
                {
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
                    "features": b.corridor_features[c.id],
                    "intervals": _intervals(inside, t),
                }
            )
        things_by_room: dict[int, int] = {}
        for th in b.things:
            things_by_room[th.room] = things_by_room.get(th.room, 0) + 1
        rooms = []
        for r in plan.rooms:
            inside = r.rect.contains(xy[:, 0], xy[:, 1])
            rooms.append(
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
                    "intervals": _intervals(inside, t),
                }
            )
        platforms = []
        for pp in b.platforms:
            m = pp.footprint().contains(xy[:, 0], xy[:, 1])
            platforms.append({**pp.summary(), "intervals": _intervals(m, t)})
        grid = None
        if plan.car_park is not None:
            r = plan.rooms[plan.car_park]
            g = r.grid
            n_cars = sum(
                1 for th in b.things if th.room == r.id and th.kind == "car" and th.where != "map"
            )
            grid = {
                "room": r.id,
                "pillars": len(g.xs) * len(g.ys),
                "pillar_size": g.size,
                "spacing": [
                    round(g.xs[1] - g.xs[0], 3) if len(g.xs) > 1 else None,
                    round(g.ys[1] - g.ys[0], 3) if len(g.ys) > 1 else None,
                ],
                "cars_in_world": n_cars,
                "intervals": _intervals(r.rect.contains(xy[:, 0], xy[:, 1]), t),
            }
        glass_parts = [pp for pp in b.parts if pp.name.startswith("glass:")]
        black = [pp for pp in b.parts if pp.albedo <= 0.05 and not pp.name.startswith("glass:")]
        changes = {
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
        segs = self.motion.segments
        pauses = [[round(s.t0, 3), round(s.t1, 3)] for s in segs if s.kind == "pause"]
        spins = [
            {"t": [round(s.t0, 3), round(s.t1, 3)], "angle_deg": round(np.degrees(s.angle), 2)}
            for s in segs
            if s.kind == "spin" and s.t0 < cfg.seconds
        ]
        moving0 = bool(np.linalg.norm(self.trajectory.velocity(np.array([0.0]))[0]) > 0.05)
        v_end = np.linalg.norm(self.trajectory.velocity(np.array([cfg.seconds]))[0])
        return {
            "generator": GENERATOR,
            "seed": cfg.seed,
            "rooms": rooms,
            "corridors": corridors,
            "platforms": platforms,
            "pillar_grid_hall": grid,
            "long_featureless_corridor": plan.long_corridor,
            "windows": [w.summary() for w in b.windows],
            "glass": {
                "panes": len(glass_parts),
                "windows": len(b.windows),
                "partitions": sum(1 for th in b.things if th.kind == "glass_partition"),
                "area_m2": round(float(sum(_area(pp) for pp in glass_parts)), 2),
                "lidar_return_probability": self.glass_return["lidar"],
                "tls_return_probability": self.glass_return["tls"],
            },
            "black_surfaces": {
                "parts": len(black),
                "things": sum(1 for th in b.things if th.black),
                "area_m2": round(float(sum(_area(pp) for pp in black)), 2),
                "albedo_max": 0.05,
            },
            "changes": changes,
            "people": {"count": len(self.people), "walkers": [w.summary() for w in self.people]},
            "route": {
                "start": self.route.start,
                "length_planned": round(self.route.length, 2),
                "events": self.route.events,
                "rooms_visited": sorted({r["id"] for r in rooms if r["intervals"]}),
                "corridors_visited": sorted({c["id"] for c in corridors if c["intervals"]}),
                "distance_walked": round(
                    float(np.linalg.norm(np.diff(p, axis=0), axis=1).sum()), 2
                ),
            },
            "motion": {
                "starts_in_motion": moving0,
                "ends_in_motion": bool(v_end > 0.05),
                "pauses_designed": pauses,
                "turns_on_the_spot": spins,
                "look_around_swings": [
                    {"t": [round(a, 3), round(a + d, 3)], "amplitude_deg": round(np.degrees(m), 2)}
                    for a, d, m in self.motion.swings
                ],
                **self.checks,
            },
            "tls_stations": len(self.stations),
            "map": self.map_info,
            "lidar_returns": {
                **self.returns,
                **(
                    {}
                    if self._lidar_rc is None
                    else {
                        "rays_cast": self._lidar_rc.stats["rays"],
                        "glass_pane_encounters": self._lidar_rc.stats["glass_in_front"],
                        "glass_pane_returns": self._lidar_rc.stats["glass_returned"],
                    }
                ),
            },
            "drawn": {k: v for k, v in self.drawn.items() if not k.startswith("_")}
            | {"imu_grade": self.drawn["_grade"]},
        }


def _area(p) -> float:
    tri = p.vertices[p.triangles]
    return float(
        0.5 * np.linalg.norm(np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]), axis=1).sum()
    )


def _region_fn(bld: Building):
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
        moved=_first_moved(bld),
        extra={"building": bld},
    )


def _first_moved(bld: Building) -> dict:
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


def prepare_procedural(config: SimConfig) -> ProceduralWorld:
    cfg, drawn = resolve_config(config)
    bld = build_building(cfg.seed, cfg.rooms, changes=apply_changes)
    rng = np.random.default_rng([int(cfg.seed), 200])
    lim, swings = _limits(cfg.platform, float(cfg.speed), rng)
    plan = _pause_plan(cfg.seconds, rng)
    need = cfg.speed * (cfg.seconds + plan.preroll) * 1.15 + 25.0
    route = plan_route(bld, need, rng)
    paths = [
        OpenPath(
            np.array([(v.x, v.y) for v in leg]), np.array([v.radius for v in leg]), bld.floor_z
        )
        for leg in route.legs()
    ]
    pose_fn, motion = design_route_motion(
        paths, PLATFORMS[cfg.platform], lim, plan, cfg.seconds, rng, _region_fn(bld), swings
    )
    traj = SplineTrajectory(pose_fn, 0.0, cfg.seconds)
    stations = place_stations(bld, np.random.default_rng([int(cfg.seed), 400]))
    scene = make_scene(bld, route, stations)
    checks = check_motion(traj, scene, cfg)
    t10 = np.arange(0.0, cfg.seconds + 1e-9, 0.1)
    _, p10 = traj.pose(t10)
    prng = np.random.default_rng([int(cfg.seed), 300])
    n_people = int(prng.integers(0, 7)) if cfg.people is None else int(cfg.people)
    x, y = p10[:, 0], p10[:, 1]  # people go where the sequence itself goes
    seen_rooms = [r.id for r in bld.plan.rooms if r.rect.contains(x, y).any()]
    seen_corrs = [c.id for c in bld.plan.corridors if c.rect.contains(x, y).any()]
    people = draw_people(bld, n_people, p10[:, :2], t10, seen_rooms, seen_corrs, prng)
    grng = np.random.default_rng([int(cfg.seed), 130])  # of the world: not of the route
    glass = {
        "lidar": float(np.round(grng.uniform(0.05, 0.2), 3)),
        "tls": float(np.round(grng.uniform(0.1, 0.3), 3)),
    }
    target = int(np.random.default_rng([int(cfg.seed), 401]).uniform(2.5e6, 5.0e6))
    return ProceduralWorld(
        cfg, drawn, bld, scene, route, motion, traj, people, stations, glass, checks, target
    )


def check_motion(traj: SplineTrajectory, scene: Scene, cfg: SimConfig) -> dict:
    """Clearance of the body (IMU) from every surface, speed, acceleration and yaw-rate maxima."""
    t = np.arange(0.0, cfg.seconds + 1e-9, 0.005)
    s = traj.spline(t)
    ds = traj._d1(t)
    dds = traj._d2(t)
    speed = np.linalg.norm(ds[:, :3], axis=1)
    acc = np.linalg.norm(dds[:, :3], axis=1)
    acc_h = np.linalg.norm(dds[:, :2], axis=1)
    yaw_rate = np.abs(ds[:, 3])
    _, w = traj.imu(t, cfg.gravity)
    rc = Raycaster(scene, "world")
    d = rc.distance(s[::4, :3], exact=False)
    return {
        "max_speed": round(float(speed.max()), 4),
        "max_acceleration": round(float(acc.max()), 4),
        "max_horizontal_acceleration": round(float(acc_h.max()), 4),
        "max_yaw_rate_deg_s": round(float(np.degrees(yaw_rate.max())), 3),
        "max_angular_rate_deg_s": round(float(np.degrees(np.linalg.norm(w, axis=1).max())), 3),
        "min_clearance_m": round(float(d.min()), 4),
        "clearance_ok": bool(d.min() >= CLEARANCE),
    }
