"""A scanned world for ``simulate_sequence``: real points meshed, a loop round the scanner.

``prepare_scanned(config)`` reads the real points (``source``), meshes them or takes the mesh
from the cache (``mesh``, ``mesh_cache``), cuts it into scene parts (``tiles``), plans the loop
(``route``) and, when asked, places a car that the map does not have (``moved``). The motion
along the loop is the fixed scenes' (``motion_design``: still at the start and in the middle,
the platform's gait, ``carrier_height``), so the GT is exact in the same way. The prior map is
the real points themselves, voxel-averaged at ``scan_map_voxel``: the engine meets real noise,
roughness and scan-line structure in its map while the sweeps come from the mesh.
Streams: [seed, 500] route, [seed, 510] the car.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np
from scipy.spatial import cKDTree

from paloc.sim.gait import carrier
from paloc.sim.prior_map import voxel_downsample
from paloc.sim.raycaster import Raycaster
from paloc.sim.scanned.ground import Ground
from paloc.sim.scanned.mesh import ScanMesh, mesh_params
from paloc.sim.scanned.mesh_cache import cached_mesh
from paloc.sim.scanned.moved import place_car
from paloc.sim.scanned.route import Loop, Obstacles, plan_loop
from paloc.sim.scanned.source import ScanSource, load_source
from paloc.sim.scanned.tiles import tile_parts
from paloc.sim.scene_types import Scene
from paloc.sim.walk_path import Path, PathSpec

if TYPE_CHECKING:
    from paloc.sim.sim_config import SimConfig

GENERATOR = "paloc-scanned/1"
ROUTE_STREAM, CAR_STREAM = 500, 510


@dataclass
class ScannedWorld:
    config: SimConfig
    source: ScanSource
    mesh: ScanMesh
    scene: Scene
    loop: Loop
    moved: dict | None
    timings: dict = field(default_factory=dict)
    map_points: int | None = None

    def build_map(self) -> np.ndarray:
        """The prior map: the real points within the radius, centroid per voxel."""
        pts = voxel_downsample(self.source.points, self.config.scan_map_voxel)
        self.map_points = len(pts)
        return pts

    def map_metadata(self) -> dict:
        """``metadata.map`` of a scanned world (its map is not a simulated TLS scan)."""
        return {
            "resolution": self.config.scan_map_voxel,
            "points": self.map_points,
            "source": f"the real points of {self.source.path.name} within "
            f"{self.source.radius:g} m of scan_origin, centroid per voxel",
            "tls_stations": [],
            "tls_step_deg": None,
            "frame": "world",
        }

    def metadata(self) -> dict:
        """``metadata.world``: the source, the mesh, the route (deterministic: no timings)."""
        return {
            "generator": GENERATOR,
            "kind": "scanned",
            "source": self.source.summary(),
            "mesh": {**self.mesh.info, "tiles": len(self.scene.parts_in("map"))},
            "route": self.loop.info,
            "moved_object": self.moved,
            "map": {"points": self.map_points, "voxel": self.config.scan_map_voxel},
        }


def prepare_scanned(config: SimConfig) -> ScannedWorld:
    t0 = time.perf_counter()
    src = load_source(config.scan_map, config.scan_origin, config.scan_radius)
    params = mesh_params(
        src.points,
        config.scan_origin,
        config.scan_radius,
        config.scan_density_quantile,
        config.scan_mesh_depth,
    )
    mesh = cached_mesh(src.points, src.sha256, params)
    t1 = time.perf_counter()
    parts = tile_parts(mesh.vertices, mesh.triangles)
    scene = Scene(
        name="scanned",
        description=f"Poisson mesh of the real points of {src.path.name} "
        f"({mesh.info['triangles']} triangles); a loop round the scanner",
        parts=parts,
        path=PathSpec(np.zeros((0, 2)), (0.0, 0.0)),  # the loop, below
        tls_stations=[],
        tls_step_deg=0.0,
        moved=None,
    )
    ground = Ground(Raycaster(scene, "world"), float(mesh.vertices[:, 2].max()) + 1.0)
    obstacles = Obstacles(mesh.vertices, mesh.triangles, src.origin)
    support = cKDTree(src.points)
    height = carrier(config.platform, config.carrier_height).height
    rng = np.random.default_rng([int(config.seed), ROUTE_STREAM])
    loop = plan_loop(ground, obstacles, support, src.origin, height, rng)
    scene.path = loop.spec
    moved = None
    if config.scan_moved_object:
        car_rng = np.random.default_rng([int(config.seed), CAR_STREAM])
        placed = place_car(Path(loop.spec), ground, obstacles, support, car_rng)
        if placed is not None:
            part, moved = placed
            scene.parts.append(part)
        else:
            moved = {"name": "car", "placed": False, "reason": "no free spot drawn"}
    scene.moved = moved
    timings = {
        "mesh_s": t1 - t0,
        "mesh_build_s": mesh.build_seconds,
        "mesh_cached": mesh.cached,
        "route_s": time.perf_counter() - t1,
    }
    return ScannedWorld(config, src, mesh, scene, loop, moved, timings)
