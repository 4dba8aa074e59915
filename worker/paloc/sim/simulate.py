"""Simulate a complete sequence: bag(s) with PointCloud2 + Imu, prior map, exact GT, metadata.

``simulate_sequence(SimConfig(...), out_dir)`` is the API (``paloc simulate`` is its CLI).
``SimConfig(world="procedural", seed=N)`` simulates a world drawn from the seed instead of a
fixed scene (``paloc.sim.procedural``; every value left unset is drawn from the seed).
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
from typing import Literal

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, field_validator, model_validator

from paloc.core.geometry import euler_to_matrix, matrix_to_quat, pose_matrix
from paloc.errors import ConfigError
from paloc.io.point_clouds import write_pcd, write_ply
from paloc.io.trajectory_io import write_tum_ns
from paloc.sim.imu import ImuNoise, ImuSamples, simulate_imu
from paloc.sim.lidar import LidarSimulator
from paloc.sim.lidar_models import MODELS, LidarModel, get_model
from paloc.sim.point_layouts import LAYOUTS, TIME_FIELDS, pointfields
from paloc.sim.prior_map import build_prior_map, cached_prior_map
from paloc.sim.scene_types import Scene
from paloc.sim.scenes import SCENES, build_scene
from paloc.sim.trajectory import PLATFORMS, SplineTrajectory, design_motion
from paloc.sim.trajectory import Path as WalkPath

IMU_RATES = (200, 250, 320, 400)  # 1e9 / rate is an integer number of ns dividing 0.1 s
SCAN_PERIOD_NS = 100_000_000
IMU_TOPIC = "/imu/data"
IMU_FRAME = "imu_link"
BAG_NAMES = {"ros1": "sequence.bag", "mcap": "sequence_mcap", "sqlite": "sequence_sqlite"}
PROCEDURAL_MIN_SECONDS = 5.0
PROCEDURAL_FIELDS = {"world", "rooms", "people"}  # left out of a fixed scene's metadata
# FusionPortable's LiDAR->IMU translation; a small rotation so the extrinsic is not identity
DEFAULT_EXTRINSIC_XYZ = (-0.0369, 0.0079, -0.0228)
DEFAULT_EXTRINSIC_RPY_DEG = (0.6, -0.9, 1.4)

ProgressFn = Callable[[str, int, int], None]


class SimConfig(BaseModel):
    """Everything that defines a simulated sequence; the same config and seed give the same
    files."""

    model_config = ConfigDict(extra="forbid")

    world: Literal["scene", "procedural"] = Field(
        "scene", description="a fixed scene, or a world drawn from the seed"
    )
    scene: Literal["mcr", "corridor", "multilevel", "campus"] = "mcr"
    rooms: int | None = Field(None, ge=1, le=12, description="procedural: rooms (drawn 3-8)")
    people: int | None = Field(None, ge=0, le=20, description="procedural: people (drawn 0-6)")
    platform: Literal["handheld", "quadruped"] = "handheld"
    lidar: Literal["os1-128", "os1-64", "os1-32", "vlp16", "hdl32", "hesai"] = "vlp16"
    seconds: float = Field(20.0, gt=0, le=3600)
    seed: int = 0
    columns: int | None = Field(None, description="Ouster: 512, 1024 or 2048; others: firings")
    range_noise: float = Field(0.03, ge=0, description="LiDAR range noise sigma, m")
    dropout: float = Field(0.01, ge=0, lt=1, description="random no-return probability")
    imu_rate: int = 400
    acc_noise_density: float = Field(1.15e-3, ge=0)
    acc_bias_rw: float = Field(3.73e-5, ge=0)
    gyro_noise_density: float = Field(5.08e-5, ge=0)
    gyro_bias_rw: float = Field(6.51e-7, ge=0)
    acc_bias_sigma: float = Field(0.01, ge=0, description="initial acc bias drawn per axis")
    gyro_bias_sigma: float = Field(2e-4, ge=0, description="initial gyro bias drawn per axis")
    gravity: float = 9.81
    noiseless: bool = Field(False, description="zero every noise, dropout and bias")
    formats: list[Literal["ros1", "mcap", "sqlite"]] = Field(default_factory=lambda: ["ros1"])
    map_resolution: float = Field(0.025, gt=0)
    map_noise: float = Field(0.003, ge=0, description="TLS range noise sigma, m")
    tls_step_deg: float | None = Field(None, gt=0, description="TLS angular step (scene's)")
    write_map: bool = True
    write_bags: bool = True
    stationary_seconds: float = Field(3.0, ge=3.0)
    speed: float | None = Field(None, gt=0, description="cruise speed (platform's range)")
    path_start: float | None = Field(None, description="arc length along the scene path at t0")
    start_time: float = Field(1_700_000_000.0, ge=0)
    extrinsic_xyz: tuple[float, float, float] = DEFAULT_EXTRINSIC_XYZ
    extrinsic_rpy_deg: tuple[float, float, float] = DEFAULT_EXTRINSIC_RPY_DEG
    lidar_topic: str | None = None
    imu_topic: str = IMU_TOPIC
    overwrite: bool = False

    @field_validator("imu_rate")
    @classmethod
    def _rate(cls, v: int) -> int:
        if v not in IMU_RATES:
            raise ValueError(f"imu_rate must be one of {IMU_RATES} (its period must divide 0.1 s)")
        return v

    @field_validator("start_time")
    @classmethod
    def _start(cls, v: float) -> float:
        ns = round(v * 1e9)
        if ns % SCAN_PERIOD_NS:
            raise ValueError("start_time must be a multiple of 0.1 s")
        return v

    @field_validator("formats")
    @classmethod
    def _formats(cls, v: list[str]) -> list[str]:
        if not v:
            raise ValueError("give at least one format")
        return list(dict.fromkeys(v))

    @model_validator(mode="after")
    def _check(self) -> SimConfig:
        if self.world == "procedural":
            fixed = {"scene", "path_start", "stationary_seconds"} & self.model_fields_set
            if fixed:
                raise ValueError(f"{sorted(fixed)} are for fixed scenes, not procedural worlds")
            if "seconds" in self.model_fields_set and self.seconds < PROCEDURAL_MIN_SECONDS:
                raise ValueError(f"procedural sequences need seconds >= {PROCEDURAL_MIN_SECONDS}")
            if self.columns is not None and "lidar" in self.model_fields_set:
                get_model(self.lidar, self.columns)
            return self
        if self.rooms is not None or self.people is not None:
            raise ValueError("rooms and people are for world='procedural'")
        minimum = 2 * (self.stationary_seconds + 0.1) + 1.0
        if self.seconds < minimum:
            raise ValueError(
                f"seconds must be >= {minimum:g} (two stationary periods of "
                f"{self.stationary_seconds:g} s and some motion)"
            )
        if self.columns is not None:
            get_model(self.lidar, self.columns)  # raises on unsupported columns
        return self

    # effective values -----------------------------------------------------------------------
    @property
    def start_ns(self) -> int:
        return round(self.start_time * 1e9)

    def effective_noise(self) -> dict:
        z = self.noiseless
        return {
            "range_noise": 0.0 if z else self.range_noise,
            "dropout": 0.0 if z else self.dropout,
            "acc_noise_density": 0.0 if z else self.acc_noise_density,
            "acc_bias_rw": 0.0 if z else self.acc_bias_rw,
            "gyro_noise_density": 0.0 if z else self.gyro_noise_density,
            "gyro_bias_rw": 0.0 if z else self.gyro_bias_rw,
            "acc_bias_sigma": 0.0 if z else self.acc_bias_sigma,
            "gyro_bias_sigma": 0.0 if z else self.gyro_bias_sigma,
            "map_noise": 0.0 if z else self.map_noise,
        }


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
        PLATFORMS[config.platform],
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

    proc = None
    if config.world == "procedural":  # everything the config leaves open comes from the seed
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
    if config.write_map and proc is not None:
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
    meta = _metadata(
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
    timings = {
        "trajectory_s": clock["trajectory"] - clock["start"],
        "imu_s": clock["imu"] - clock["trajectory"],
        "map_s": clock["map"] - clock["imu"],
        "scans_s": clock["scans"] - clock["map"],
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


def _metadata(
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
) -> dict:
    start_ns = config.start_ns
    tfield, tunit, tref = TIME_FIELDS[model.layout]
    dump = config.model_dump(
        mode="json", exclude=PROCEDURAL_FIELDS if config.world == "scene" else None
    )
    return {
        "format": "paloc-sim/1",
        "scene": scene.name,
        "scene_description": scene.description,
        "platform": config.platform,
        "lidar": {
            **model.summary(),
            "elevations_deg": list(model.elevations_deg),
            "point_fields": [list(f) for f in pointfields(LAYOUTS[model.layout])],
            "point_step": LAYOUTS[model.layout].itemsize,
            "time_field": {"name": tfield, "unit": tunit, "reference": tref},
        },
        "topics": {
            "lidar": lidar_topic,
            "lidar_msgtype": "sensor_msgs/msg/PointCloud2",
            "imu": config.imu_topic,
            "imu_msgtype": "sensor_msgs/msg/Imu",
        },
        "frames": {"world": "world (= map)", "body": IMU_FRAME, "lidar": model.frame_id},
        "seed": config.seed,
        "config": dump,
        "noise": {
            "lidar_range_sigma": noise["range_noise"],
            "lidar_dropout": noise["dropout"],
            "imu": {
                "acc_noise_density": noise["acc_noise_density"],
                "acc_bias_random_walk": noise["acc_bias_rw"],
                "gyro_noise_density": noise["gyro_noise_density"],
                "gyro_bias_random_walk": noise["gyro_bias_rw"],
                "acc_bias_initial": [float(v) for v in ba0],
                "gyro_bias_initial": [float(v) for v in bg0],
                "units": "m/s^2/sqrt(Hz), m/s^3/sqrt(Hz), rad/s/sqrt(Hz), rad/s^2/sqrt(Hz)",
            },
            "map_range_sigma": noise["map_noise"],
        },
        "imu_rate": config.imu_rate,
        "scan_rate": model.rate_hz,
        "T_imu_lidar": T_bl.tolist(),
        "T_imu_lidar_note": "4x4, maps LiDAR-frame points into the IMU (body) frame",
        "gravity": [0.0, 0.0, -float(config.gravity)],
        "gravity_note": "world z up; the IMU reports specific force (+g on z when level, still)",
        "stationary_intervals": [
            [(start_ns + round(a * 1e9)) * 1e-9, (start_ns + round(b * 1e9)) * 1e-9]
            for a, b in stationary
        ],
        "stationary_intervals_relative": [[a, b] for a, b in stationary],
        "start_stamp": start_ns * 1e-9,
        "end_stamp": (start_ns + round(config.seconds * 1e9)) * 1e-9,
        "first_scan_stamp": int(scan_abs_ns[0]) * 1e-9,
        "last_scan_stamp": int(scan_abs_ns[-1]) * 1e-9,
        "start_ns": start_ns,
        "num_scans": len(scan_abs_ns),
        "num_imu": len(imu_abs_ns),
        "num_points": int(points_total) if config.write_bags else None,
        "initial_pose": {
            "T_world_body": _pose_matrix(traj, 0.0),
            "T_world_lidar": (np.asarray(_pose_matrix(traj, 0.0)) @ T_bl).tolist(),
        },
        "trajectory": {
            k: (float(v) if isinstance(v, float | np.floating) else v) for k, v in motion.items()
        },
        "map": {
            "resolution": config.map_resolution,
            "points": None if map_points is None else len(map_points),
            "tls_stations": [list(s) for s in scene.tls_stations],
            "tls_step_deg": config.tls_step_deg or scene.tls_step_deg,
            "frame": "world",
        },
        "moved_object": scene.moved,
        "degenerate_point": scene.degenerate_point,
        "files": {k: str(p.relative_to(out)) for k, p in files.items()},
    }


def _pose_matrix(traj: SplineTrajectory, t: float) -> list:
    R, p = traj.pose(np.array([t]))
    return pose_matrix(R[0], p[0]).tolist()


__all__ = ["SimConfig", "SimResult", "simulate_sequence", "MODELS", "SCENES", "IMU_RATES"]
