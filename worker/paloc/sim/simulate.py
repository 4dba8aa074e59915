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
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from paloc.core.geometry import euler_to_matrix, matrix_to_quat, pose_matrix
from paloc.errors import ConfigError
from paloc.io.point_clouds import write_pcd, write_ply
from paloc.io.trajectory_io import write_tum_ns
from paloc.sim.gait import carrier
from paloc.sim.imu import ImuNoise, ImuSamples, simulate_imu
from paloc.sim.lidar import LidarSimulator
from paloc.sim.lidar_models import MODELS, LidarModel, get_model
from paloc.sim.motion_design import design_motion
from paloc.sim.prior_map import build_prior_map, cached_prior_map
from paloc.sim.scene_types import Scene
from paloc.sim.scenes import SCENES, build_scene
from paloc.sim.sim_config import IMU_RATES, SCAN_PERIOD_NS, SimConfig
from paloc.sim.sim_metadata import IMU_FRAME, sequence_metadata
from paloc.sim.trajectory import SplineTrajectory
from paloc.sim.walk_path import Path as WalkPath

BAG_NAMES = {"ros1": "sequence.bag", "mcap": "sequence_mcap", "sqlite": "sequence_sqlite"}

ProgressFn = Callable[[str, int, int], None]


@dataclass
class SimResult:
    config: SimConfig
    out_dir: Path
    files: dict[str, Path]
    metadata: dict
    scene: Scene
    model: LidarModel
    trajectory: SplineTrajectory  # relative time (seconds after start_time)
    T_imu_lidar: np.ndarray
    imu: ImuSamples
    scan_stamps_ns: np.ndarray  # absolute header stamps
    map_points: np.ndarray | None = None
    timings: dict = field(default_factory=dict)

    @property
    def start_ns(self) -> int:
        return self.config.start_ns

    def rel(self, t_abs: np.ndarray | float) -> np.ndarray:
        return np.asarray(t_abs, dtype=np.float64) - self.config.start_time

    def gt_pose(self, t_abs: np.ndarray | float) -> tuple[np.ndarray, np.ndarray]:
        """Exact body pose (R_world_body, p_world_body) at absolute times."""
        return self.trajectory.pose(np.atleast_1d(self.rel(t_abs)))

    def lidar_pose(self, t_abs: np.ndarray | float) -> tuple[np.ndarray, np.ndarray]:
        """Exact LiDAR pose in the world, body pose * T_imu_lidar."""
        R, p = self.gt_pose(t_abs)
        Rl = R @ self.T_imu_lidar[:3, :3]
        pl = p + np.einsum("...ij,j->...i", R, self.T_imu_lidar[:3, 3])
        return Rl, pl


def extrinsic_matrix(xyz, rpy_deg) -> np.ndarray:
    r, p, y = np.deg2rad(rpy_deg)
    return pose_matrix(euler_to_matrix(np.array([y, p, r])), xyz)


def build_trajectory(config: SimConfig, scene: Scene) -> tuple[SplineTrajectory, dict]:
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

    def report(stage: str, done: int, total: int) -> None:
        if progress is not None:
            progress(stage, done, total)

    files: dict[str, Path] = {}
    if config.write_bags:
        for fmt in config.formats:
            files[f"bag_{fmt}"] = out / BAG_NAMES[fmt]
    files.update(
        {
            "gt_imu": out / "gt_imu.tum",
            "gt_scans": out / "gt_scans.tum",
            "imu_bias": out / "imu_bias.txt",
            "metadata": out / "metadata.json",
        }
    )
    if config.write_map:
        files["map_pcd"] = out / "map.pcd"
        files["map_ply"] = out / "map.ply"
    if not config.overwrite:
        existing = [p.name for p in files.values() if p.exists()]
        if existing:
            raise ConfigError("out", f"{out} already holds {existing}; use overwrite")

    proc = scan = None
    if config.world == "scanned":  # a mesh of real points, a loop round the scanner
        from paloc.sim.scanned.world import prepare_scanned

        scan = prepare_scanned(config)
        scene = scan.scene
        traj, motion = build_trajectory(config, scene)
    elif config.world == "procedural":  # everything the config leaves open comes from the seed
        from paloc.sim.procedural.world import prepare_procedural

        proc = prepare_procedural(config)
        config = proc.config
        scene, traj = proc.scene, proc.trajectory
        motion = {"speed": config.speed, **proc.motion.info}
    else:
        scene = build_scene(config.scene)
        traj, motion = build_trajectory(config, scene)
    noise = config.effective_noise()
    model = get_model(config.lidar, config.columns)
    T_bl = extrinsic_matrix(config.extrinsic_xyz, config.extrinsic_rpy_deg)
    clock["trajectory"] = time.perf_counter()

    # IMU
    rng = np.random.default_rng([config.seed, 4])
    ba0 = rng.normal(0.0, 1.0, 3) * noise["acc_bias_sigma"]
    bg0 = rng.normal(0.0, 1.0, 3) * noise["gyro_bias_sigma"]
    imu = simulate_imu(
        traj,
        config.imu_rate,
        config.seconds,
        config.gravity,
        ImuNoise(
            noise["acc_noise_density"],
            noise["acc_bias_rw"],
            noise["gyro_noise_density"],
            noise["gyro_bias_rw"],
            tuple(ba0),
            tuple(bg0),
        ),
        config.seed,
    )
    imu_abs_ns = imu.t_ns + config.start_ns

    # GT files
    R_i, p_i = traj.pose(imu.t)
    write_tum_ns(files["gt_imu"], imu_abs_ns, p_i, matrix_to_quat(R_i))
    n_scans = int(np.floor(config.seconds * 10 + 1e-9))
    scan_rel_ns = np.arange(n_scans, dtype=np.int64) * SCAN_PERIOD_NS
    scan_abs_ns = scan_rel_ns + config.start_ns
    R_s, p_s = traj.pose(scan_rel_ns * 1e-9)
    write_tum_ns(files["gt_scans"], scan_abs_ns, p_s, matrix_to_quat(R_s))
    np.savetxt(
        files["imu_bias"],
        np.column_stack([imu_abs_ns * 1e-9, imu.acc_bias, imu.gyr_bias]),
        fmt=["%.9f"] + ["%.12e"] * 6,
        header="t bax bay baz bgx bgy bgz",
    )
    clock["imu"] = time.perf_counter()

    # prior map
    map_points = None
    if config.write_map and scan is not None:
        map_points = scan.build_map()
        write_pcd(files["map_pcd"], map_points)
        write_ply(files["map_ply"], map_points)
    elif config.write_map and proc is not None:
        map_points = proc.build_map(noise["map_noise"], lambda d, t: report("map", d, t))
        config = proc.config  # with the map's voxel size and TLS step
        write_pcd(files["map_pcd"], map_points)
        write_ply(files["map_ply"], map_points)
    elif config.write_map:
        map_args = (config.map_resolution, noise["map_noise"], config.seed, config.tls_step_deg)
        if progress is None:
            map_points = cached_prior_map(config.scene, *map_args)
        else:  # the CLI: one map per process, with progress
            map_points = build_prior_map(
                scene, *map_args, progress=lambda d, t: report("map", d, t)
            )
        write_pcd(files["map_pcd"], map_points)
        write_ply(files["map_ply"], map_points)
    clock["map"] = time.perf_counter()

    # LiDAR + bags
    lidar_topic = config.lidar_topic or model.topic
    sim = LidarSimulator(
        model,
        scene.raycaster("world") if proc is None else proc.lidar_raycaster(),
        traj,
        T_bl,
        range_noise=noise["range_noise"],
        dropout=noise["dropout"],
        seed=config.seed,
    )
    writers = []
    if config.write_bags:
        from paloc.io.bag_writer import BagWriter

        writers = [BagWriter(files[f"bag_{fmt}"], fmt, overwrite=True) for fmt in config.formats]
    points_total = 0
    try:
        for w in writers:
            w.__enter__()
        var_g = noise["gyro_noise_density"] ** 2 * config.imu_rate
        var_a = noise["acc_noise_density"] ** 2 * config.imu_rate

        def write_imu(i0: int, i1: int) -> None:
            for w in writers:
                w.write_imu_batch(
                    config.imu_topic,
                    imu_abs_ns[i0:i1],
                    IMU_FRAME,
                    imu.acc[i0:i1],
                    imu.gyr[i0:i1],
                    acc_cov=np.eye(3) * var_a,
                    gyr_cov=np.eye(3) * var_g,
                )

        i_imu = 0
        for k in range(n_scans if writers else 0):  # sweeps only feed the bags
            stamp_ns = int(scan_abs_ns[k])
            i_next = int(np.searchsorted(imu_abs_ns, stamp_ns, side="right"))
            write_imu(i_imu, i_next)  # IMU up to and including the scan stamp first
            i_imu = i_next
            sweep = sim.sweep(scan_rel_ns[k] * 1e-9, index=k, stamp_abs=stamp_ns * 1e-9)
            points_total += len(sweep.t)
            if proc is not None:
                proc.observe(sweep)
            for w in writers:
                w.write_pointcloud2(lidar_topic, stamp_ns, model.frame_id, sweep.cloud)
            report("scans", k + 1, n_scans)
        if writers:
            write_imu(i_imu, len(imu_abs_ns))
    finally:
        for w in writers:
            w.__exit__(None, None, None)
    clock["scans"] = time.perf_counter()

    stationary = traj.stationary_intervals(min_length=1.0)
    meta = sequence_metadata(
        config,
        scene,
        model,
        T_bl,
        motion,
        noise,
        ba0,
        bg0,
        files,
        out,
        lidar_topic,
        scan_abs_ns,
        imu_abs_ns,
        stationary,
        map_points,
        points_total,
        traj,
    )
    if proc is not None:
        meta["world"] = proc.metadata()
    if scan is not None:
        meta["map"] = scan.map_metadata()
        meta["world"] = scan.metadata()
    timings = {
        "trajectory_s": clock["trajectory"] - clock["start"],
        "imu_s": clock["imu"] - clock["trajectory"],
        "map_s": clock["map"] - clock["imu"],
        "scans_s": clock["scans"] - clock["map"],
        **({} if scan is None else scan.timings),
    }
    files["metadata"].write_text(json.dumps(meta, indent=2) + "\n")
    return SimResult(
        config=config,
        out_dir=out,
        files=files,
        metadata=meta,
        scene=scene,
        model=model,
        trajectory=traj,
        T_imu_lidar=T_bl,
        imu=imu,
        scan_stamps_ns=scan_abs_ns,
        map_points=map_points,
        timings=timings,
    )


__all__ = ["SimConfig", "SimResult", "simulate_sequence", "MODELS", "SCENES", "IMU_RATES"]
