"""Simulate a complete sequence: bag(s) with PointCloud2 + Imu, prior map, exact GT, metadata.

``simulate_sequence(SimConfig(...), out_dir)`` is the API (``paloc simulate`` is its CLI).
``SimConfig(world="procedural", seed=N)`` simulates a world drawn from the seed instead of a
fixed scene (``paloc.sim.procedural``; every value left unset is drawn from the seed);
``SimConfig(world="scanned", scan_map=PATH)`` one whose surfaces are a mesh of real points
(``paloc.sim.scanned``; the prior map is the real points).
Files written into ``out_dir``:

- ``sequence.bag`` (ros1), ``sequence_mcap/`` and ``sequence_sqlite/`` (ROS2 bag directories),
  per ``formats``: sensor_msgs/PointCloud2 on the model's topic, sensor_msgs/Imu on /imu/data;
- ``map.pcd`` (binary) and ``map.ply`` (binary little endian): the TLS prior map, world frame;
- ``gt_imu.tum`` (at every IMU sample) and ``gt_scans.tum`` (at every scan header stamp): the
  exact body (= IMU) pose in the world frame, ``t x y z qx qy qz qw``;
- ``imu_bias.txt``: ``t bax bay baz bgx bgy bgz``, the true biases at every IMU sample;
- ``metadata.json``: everything needed to interpret the above (see ``docs/simulator.md``).

Times: the sequence starts at ``start_time`` (a multiple of 0.1 s); scan k has header stamp
``start + 0.1 k`` (the sweep start) and the IMU period divides 0.1 s, so every scan stamp is an
IMU sample time and the GT at scan stamps is exact.
"""

from __future__ import annotations

import json
import time
from pathlib import Path

import numpy as np

from paloc.core.geometry import euler_to_matrix, pose_matrix
from paloc.io.point_clouds import write_pcd, write_ply
from paloc.sim.bag_recording import BagStreams, ProgressFn, open_bag_writers, record_sweeps
from paloc.sim.ground_truth import scan_stamps, write_ground_truth
from paloc.sim.lidar import LidarSimulator
from paloc.sim.lidar_models import MODELS, LidarModel, get_model
from paloc.sim.scenes import SCENES
from paloc.sim.sequence_imu import sequence_imu
from paloc.sim.sim_config import IMU_RATES, SimConfig
from paloc.sim.sim_files import BAG_NAMES, output_files
from paloc.sim.sim_metadata import SequenceFacts, sequence_metadata
from paloc.sim.sim_result import SimResult
from paloc.sim.sim_world import SimWorld, build_trajectory, build_world


def extrinsic_matrix(xyz, rpy_deg) -> np.ndarray:
    r, p, y = np.deg2rad(rpy_deg)
    return pose_matrix(euler_to_matrix(np.array([y, p, r])), xyz)


def simulate_sequence(
    config: SimConfig | dict,
    out_dir: str | Path,
    progress: ProgressFn | None = None,
) -> SimResult:
    """Simulate and write one sequence; returns the in-memory GT and the file paths."""
    if isinstance(config, dict):
        config = SimConfig(**config)
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    clock = {"start": time.perf_counter()}
    files = output_files(config, out)

    world = build_world(config)
    config, traj = world.config, world.trajectory
    noise = config.effective_noise()
    model = get_model(config.lidar, config.columns)
    T_bl = extrinsic_matrix(config.extrinsic_xyz, config.extrinsic_rpy_deg)
    clock["trajectory"] = time.perf_counter()

    imu = sequence_imu(config, traj, noise)
    scans = scan_stamps(config)
    write_ground_truth(files, traj, imu, scans)
    clock["imu"] = time.perf_counter()

    map_points = _write_prior_map(world, noise["map_noise"], files, progress)
    config = world.config  # a procedural map sets its voxel size and TLS step
    clock["map"] = time.perf_counter()

    lidar_topic = config.lidar_topic or model.topic
    lidar = _lidar_simulator(world, model, T_bl, noise)
    points_total = 0
    if config.write_bags:  # sweeps only feed the bags
        with open_bag_writers(files, config.formats) as writers:
            bags = BagStreams(
                writers, lidar_topic, model.frame_id, config.imu_topic, config.imu_rate, noise
            )
            points_total = record_sweeps(bags, lidar, imu, scans, world.observe, progress)
    clock["scans"] = time.perf_counter()

    facts = SequenceFacts(
        config=config,
        scene=world.scene,
        model=model,
        T_imu_lidar=T_bl,
        trajectory=traj,
        motion=world.motion,
        noise=noise,
        imu=imu,
        scan_abs_ns=scans.abs_ns,
        lidar_topic=lidar_topic,
        map_size=None if map_points is None else len(map_points),
        points_total=points_total,
        files=files,
        out=out,
    )
    meta = sequence_metadata(facts) | world.metadata()
    files["metadata"].write_text(json.dumps(meta, indent=2) + "\n")
    return SimResult(
        config=config,
        out_dir=out,
        files=files,
        metadata=meta,
        scene=world.scene,
        model=model,
        trajectory=traj,
        T_imu_lidar=T_bl,
        imu=imu.samples,
        scan_stamps_ns=scans.abs_ns,
        map_points=map_points,
        timings=_timings(clock, world),
    )


def _lidar_simulator(
    world: SimWorld, model: LidarModel, T_bl: np.ndarray, noise: dict
) -> LidarSimulator:
    """The LiDAR on the body, seeing what the world's raycaster returns, with the noise."""
    return LidarSimulator(
        model,
        world.lidar_raycaster(),
        world.trajectory,
        T_bl,
        range_noise=noise["range_noise"],
        dropout=noise["dropout"],
        seed=world.config.seed,
    )


def _write_prior_map(
    world: SimWorld, map_noise: float, files: dict[str, Path], progress: ProgressFn | None
) -> np.ndarray | None:
    """Build and write the prior map (PCD and PLY) when the config asks for one."""
    if not world.config.write_map:
        return None
    map_progress = None if progress is None else (lambda d, t: progress("map", d, t))
    points = world.prior_map(map_noise, map_progress)
    write_pcd(files["map_pcd"], points)
    write_ply(files["map_ply"], points)
    return points


def _timings(clock: dict[str, float], world: SimWorld) -> dict:
    """Seconds per stage (and a scanned world's meshing and route)."""
    return {
        "trajectory_s": clock["trajectory"] - clock["start"],
        "imu_s": clock["imu"] - clock["trajectory"],
        "map_s": clock["map"] - clock["imu"],
        "scans_s": clock["scans"] - clock["map"],
        **world.timings,
    }


__all__ = [
    "BAG_NAMES",
    "IMU_RATES",
    "MODELS",
    "SCENES",
    "SimConfig",
    "SimResult",
    "build_trajectory",
    "extrinsic_matrix",
    "simulate_sequence",
]
