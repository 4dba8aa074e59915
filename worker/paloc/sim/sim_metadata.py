"""``metadata.json`` of a simulated sequence: everything needed to interpret its files.

The simulator's files are only ground truth with their description: topics and frames, the
LiDAR's point layout and time convention, the noise actually applied (with the drawn initial
biases), the extrinsic, gravity, the stationary intervals, stamps and counts, the initial
pose, the trajectory's parameters, the prior map and the moved object (``docs/simulator.md``).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from paloc.core.geometry import pose_matrix
from paloc.sim.point_layouts import LAYOUTS, TIME_FIELDS, pointfields
from paloc.sim.sim_config import SCANNED_FIELDS, TLS_FIELDS
from paloc.sim.trajectory import SplineTrajectory

if TYPE_CHECKING:
    from paloc.sim.lidar_models import LidarModel
    from paloc.sim.scene_types import Scene
    from paloc.sim.sequence_imu import SequenceImu
    from paloc.sim.sim_config import SimConfig

IMU_FRAME = "imu_link"
PROCEDURAL_FIELDS = {"world", "rooms", "people"}  # left out of a fixed scene's metadata
# what each world's metadata.config leaves out: the fields of the other kinds of world
CONFIG_EXCLUDE = {
    "scene": PROCEDURAL_FIELDS | SCANNED_FIELDS,
    "procedural": SCANNED_FIELDS,
    "scanned": {"scene", "rooms", "people"} | TLS_FIELDS,
}


@dataclass(frozen=True)
class SequenceFacts:
    """What ``metadata.json`` describes, gathered from the stages of ``simulate_sequence``."""

    config: SimConfig
    scene: Scene
    model: LidarModel
    T_imu_lidar: np.ndarray
    trajectory: SplineTrajectory
    motion: dict  # the parameters the motion was designed with
    noise: dict  # the effective noise (``SimConfig.effective_noise``)
    imu: SequenceImu
    scan_abs_ns: np.ndarray
    lidar_topic: str
    map_size: int | None  # points in the prior map; None: no map written
    points_total: int  # points in the bags' sweeps
    files: dict[str, Path]
    out: Path


def sequence_metadata(facts: SequenceFacts) -> dict:
    """The content of ``metadata.json``; stamps are absolute ns."""
    config, model = facts.config, facts.model
    dump = config.model_dump(mode="json", exclude=set(CONFIG_EXCLUDE[config.world]))
    return {
        "format": "paloc-sim/1",
        "scene": facts.scene.name,
        "scene_description": facts.scene.description,
        "platform": config.platform,
        "lidar": _lidar(model),
        "topics": {
            "lidar": facts.lidar_topic,
            "lidar_msgtype": "sensor_msgs/msg/PointCloud2",
            "imu": config.imu_topic,
            "imu_msgtype": "sensor_msgs/msg/Imu",
        },
        "frames": {"world": "world (= map)", "body": IMU_FRAME, "lidar": model.frame_id},
        "seed": config.seed,
        "config": dump,
        "noise": _noise(facts.noise, facts.imu),
        "imu_rate": config.imu_rate,
        "scan_rate": model.rate_hz,
        "T_imu_lidar": facts.T_imu_lidar.tolist(),
        "T_imu_lidar_note": "4x4, maps LiDAR-frame points into the IMU (body) frame",
        "gravity": [0.0, 0.0, -float(config.gravity)],
        "gravity_note": "world z up; the IMU reports specific force (+g on z when level, still)",
        **_stamps(facts),
        "initial_pose": {
            "T_world_body": _pose_matrix(facts.trajectory, 0.0),
            "T_world_lidar": (
                np.asarray(_pose_matrix(facts.trajectory, 0.0)) @ facts.T_imu_lidar
            ).tolist(),
        },
        "trajectory": {
            k: (float(v) if isinstance(v, float | np.floating) else v)
            for k, v in facts.motion.items()
        },
        "map": {
            "resolution": config.map_resolution,
            "points": facts.map_size,
            "tls_stations": [list(s) for s in facts.scene.tls_stations],
            "tls_step_deg": config.tls_step_deg or facts.scene.tls_step_deg,
            "frame": "world",
        },
        "moved_object": facts.scene.moved,
        "degenerate_point": facts.scene.degenerate_point,
        "files": {k: str(p.relative_to(facts.out)) for k, p in facts.files.items()},
    }


def _lidar(model: LidarModel) -> dict:
    """The model, its beams and the point layout a reader needs to decode the clouds."""
    tfield, tunit, tref = TIME_FIELDS[model.layout]
    return {
        **model.summary(),
        "elevations_deg": list(model.elevations_deg),
        "point_fields": [list(f) for f in pointfields(LAYOUTS[model.layout])],
        "point_step": LAYOUTS[model.layout].itemsize,
        "time_field": {"name": tfield, "unit": tunit, "reference": tref},
    }


def _noise(noise: dict, imu: SequenceImu) -> dict:
    """The noise actually applied, with the initial biases as drawn."""
    return {
        "lidar_range_sigma": noise["range_noise"],
        "lidar_dropout": noise["dropout"],
        "imu": {
            "acc_noise_density": noise["acc_noise_density"],
            "acc_bias_random_walk": noise["acc_bias_rw"],
            "gyro_noise_density": noise["gyro_noise_density"],
            "gyro_bias_random_walk": noise["gyro_bias_rw"],
            "acc_bias_initial": [float(v) for v in imu.acc_bias0],
            "gyro_bias_initial": [float(v) for v in imu.gyro_bias0],
            "units": "m/s^2/sqrt(Hz), m/s^3/sqrt(Hz), rad/s/sqrt(Hz), rad/s^2/sqrt(Hz)",
        },
        "map_range_sigma": noise["map_noise"],
    }


def _stamps(facts: SequenceFacts) -> dict:
    """The stationary intervals (absolute and relative), the sequence's stamps and counts."""
    config = facts.config
    start_ns = config.start_ns
    stationary = facts.trajectory.stationary_intervals(min_length=1.0)
    return {
        "stationary_intervals": [
            [(start_ns + round(a * 1e9)) * 1e-9, (start_ns + round(b * 1e9)) * 1e-9]
            for a, b in stationary
        ],
        "stationary_intervals_relative": [[a, b] for a, b in stationary],
        "start_stamp": start_ns * 1e-9,
        "end_stamp": (start_ns + round(config.seconds * 1e9)) * 1e-9,
        "first_scan_stamp": int(facts.scan_abs_ns[0]) * 1e-9,
        "last_scan_stamp": int(facts.scan_abs_ns[-1]) * 1e-9,
        "start_ns": start_ns,
        "num_scans": len(facts.scan_abs_ns),
        "num_imu": len(facts.imu.abs_ns),
        "num_points": int(facts.points_total) if config.write_bags else None,
    }


def _pose_matrix(traj: SplineTrajectory, t: float) -> list:
    R, p = traj.pose(np.array([t]))
    return pose_matrix(R[0], p[0]).tolist()
