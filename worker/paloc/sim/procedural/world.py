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

from paloc.sim.gait import carrier
from paloc.sim.procedural.building import Building, build_building
from paloc.sim.procedural.changes import apply_changes
from paloc.sim.procedural.checks import check_motion
from paloc.sim.procedural.choices import motion_limits, pause_plan, resolve_config
from paloc.sim.procedural.metadata import world_metadata
from paloc.sim.procedural.motion import RouteMotion, design_route_motion
from paloc.sim.procedural.path import OpenPath
from paloc.sim.procedural.people import Walker, draw_people
from paloc.sim.procedural.raycast import WorldRaycaster
from paloc.sim.procedural.route import Route, plan_route
from paloc.sim.procedural.scene import make_scene, region_fn
from paloc.sim.procedural.tls import build_map, place_stations
from paloc.sim.scene_types import Scene
from paloc.sim.trajectory import SplineTrajectory

if TYPE_CHECKING:
    from paloc.sim.lidar import Sweep
    from paloc.sim.sim_config import SimConfig

__all__ = ["ProceduralWorld", "check_motion", "make_scene", "prepare_procedural", "resolve_config"]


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
        return world_metadata(self)


def prepare_procedural(config: SimConfig) -> ProceduralWorld:
    cfg, drawn = resolve_config(config)
    bld = build_building(cfg.seed, cfg.rooms, changes=apply_changes)
    rng = np.random.default_rng([int(cfg.seed), 200])
    lim, swings = motion_limits(cfg.platform, float(cfg.speed), rng)
    plan = pause_plan(cfg.seconds, rng)
    need = cfg.speed * (cfg.seconds + plan.preroll) * 1.15 + 25.0
    route = plan_route(bld, need, rng)
    paths = [
        OpenPath(
            np.array([(v.x, v.y) for v in leg]), np.array([v.radius for v in leg]), bld.floor_z
        )
        for leg in route.legs()
    ]
    pose_fn, motion = design_route_motion(
        paths,
        carrier(cfg.platform, cfg.carrier_height),
        lim,
        plan,
        cfg.seconds,
        rng,
        region_fn(bld),
        swings,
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
