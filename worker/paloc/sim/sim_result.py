"""What ``simulate_sequence`` returns: the files it wrote and the exact ground truth in memory,
so tests and benchmarks can compare an estimate with the truth without reading the files back.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from paloc.sim.imu import ImuSamples
from paloc.sim.lidar_models import LidarModel
from paloc.sim.scene_types import Scene
from paloc.sim.sim_config import SimConfig
from paloc.sim.trajectory import SplineTrajectory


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
