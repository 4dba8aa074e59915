"""The world a sequence is simulated in, behind one interface whatever its kind.

A fixed scene (``scenes``), a procedural world drawn from the seed (``procedural``) or a mesh
of real points (``scanned``) each give the scene, the exact trajectory and its motion
parameters, a prior map, the raycaster the LiDAR sees and extra metadata; ``SimWorld`` holds
the one that ``SimConfig.world`` names, so ``simulate_sequence`` does not branch on the kind.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from paloc.sim.gait import carrier
from paloc.sim.motion_design import design_motion
from paloc.sim.prior_map import build_prior_map, cached_prior_map
from paloc.sim.scene_types import Scene
from paloc.sim.scenes import build_scene
from paloc.sim.trajectory import SplineTrajectory
from paloc.sim.walk_path import Path as WalkPath

if TYPE_CHECKING:
    from paloc.sim.lidar import Sweep
    from paloc.sim.procedural.world import ProceduralWorld
    from paloc.sim.raycaster import Raycaster
    from paloc.sim.scanned.world import ScannedWorld
    from paloc.sim.sim_config import SimConfig

MapProgress = Callable[[int, int], None]


def build_trajectory(config: SimConfig, scene: Scene) -> tuple[SplineTrajectory, dict]:
    """The walk along a fixed (or scanned) scene's path and the parameters it was drawn with."""
    path = WalkPath(scene.path)
    rng = np.random.default_rng([config.seed, 0])
    pose_fn, plan = design_motion(
        path,
        carrier(config.platform, config.carrier_height),
        config.seconds,
        config.stationary_seconds + 0.1,
        rng,
        speed=config.speed,
        path_start=config.path_start,
    )
    traj = SplineTrajectory(pose_fn, 0.0, config.seconds)
    info = {
        "speed": plan.speed,
        "path_length": path.length,
        "path_start": plan.path_start,
        "mid_stop_path_s": path.anchor_s,
        **plan.params,
    }
    return traj, info


@dataclass
class SimWorld:
    """The scene and motion of one sequence, and its procedural or scanned world if any.

    ``config`` is the resolved config: a procedural world fills in what the seed draws, and its
    prior map the voxel size and TLS step it chose."""

    config: SimConfig
    scene: Scene
    trajectory: SplineTrajectory
    motion: dict
    procedural: ProceduralWorld | None = None
    scanned: ScannedWorld | None = None

    def prior_map(self, map_noise: float, progress: MapProgress | None) -> np.ndarray:
        """The prior map's points; ``progress`` None (the API) memoises a fixed scene's map."""
        if self.scanned is not None:
            return self.scanned.build_map()
        if self.procedural is not None:
            points = self.procedural.build_map(map_noise, progress or _no_progress)
            self.config = self.procedural.config  # with the map's voxel size and TLS step
            return points
        cfg = self.config
        map_args = (cfg.map_resolution, map_noise, cfg.seed, cfg.tls_step_deg)
        if progress is None:
            return cached_prior_map(cfg.scene, *map_args)
        return build_prior_map(self.scene, *map_args, progress=progress)  # the CLI: one map

    def lidar_raycaster(self) -> Raycaster:
        """What the LiDAR sees: a procedural world's adds glass pass-through and people."""
        if self.procedural is not None:
            return self.procedural.lidar_raycaster()
        return self.scene.raycaster("world")

    def observe(self, sweep: Sweep) -> None:
        """Let a procedural world count what the sweep's returns hit."""
        if self.procedural is not None:
            self.procedural.observe(sweep)

    def metadata(self) -> dict:
        """The blocks of ``metadata.json`` that the world replaces or adds (``world``, ``map``)."""
        if self.procedural is not None:
            return {"world": self.procedural.metadata()}
        if self.scanned is not None:
            return {"map": self.scanned.map_metadata(), "world": self.scanned.metadata()}
        return {}

    @property
    def timings(self) -> dict:
        """A scanned world's meshing and route times (the others have none of their own)."""
        return {} if self.scanned is None else self.scanned.timings


def _no_progress(done: int, total: int) -> None:
    """A procedural map always gets a callback; the API's reports go nowhere."""


def build_world(config: SimConfig) -> SimWorld:
    """The world ``config.world`` names, with its trajectory."""
    if config.world == "scanned":  # a mesh of real points, a loop round the scanner
        from paloc.sim.scanned.world import prepare_scanned

        scan = prepare_scanned(config)
        traj, motion = build_trajectory(config, scan.scene)
        return SimWorld(config, scan.scene, traj, motion, scanned=scan)
    if config.world == "procedural":  # everything the config leaves open comes from the seed
        from paloc.sim.procedural.world import prepare_procedural

        proc = prepare_procedural(config)
        motion = {"speed": proc.config.speed, **proc.motion.info}
        return SimWorld(proc.config, proc.scene, proc.trajectory, motion, procedural=proc)
    scene = build_scene(config.scene)
    traj, motion = build_trajectory(config, scene)
    return SimWorld(config, scene, traj, motion)
