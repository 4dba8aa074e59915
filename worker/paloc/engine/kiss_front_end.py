"""KISS-ICP scan-to-local-map registration on its own: the part of the front end that needs
nothing from the back end, so that it can run ahead of it in another process.

It deskews each sweep with its own motion (the gyro's rotation when an IMU exists, its last
step's velocity) and registers it against its voxel-hash local map, from an IMU-rotated
constant-velocity prediction, all in the body (IMU) frame. The back end deskews the same sweep
again with its own state for the map factor (``odometry.py``): only this registration's
local map sees the front end's own deskew.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from paloc.core.arrays import FloatArray
from paloc.core.geometry import pose_matrix, so3_log
from paloc.engine.config import OdometryConfig
from paloc.engine.deskew import deskew, rotation_between, sweep_motion
from paloc.io.types import ImuData


@dataclass
class FrontEndStep:
    """One registered sweep: the body pose at its start in the odometry frame, and the
    velocities the front end held before it (the back end's deskew falls back to them)."""

    T: FloatArray  # 4x4
    velocity: FloatArray  # (3,) m/s, body frame, before this sweep
    omega: FloatArray  # (3,) rad/s


class KissFrontEnd:
    """KISS-ICP's registration, adaptive threshold and voxel-hash local map (the ``kiss_icp``
    package), on body-frame sweeps deskewed with the front end's own motion."""

    def __init__(
        self,
        cfg: OdometryConfig,
        T_imu_lidar: FloatArray,
        min_range: float,
        max_range: float,
        imu: ImuData | None,
    ):
        from kiss_icp.config import KISSConfig
        from kiss_icp.registration import get_registration

        kcfg = KISSConfig()
        kcfg.data.max_range = max_range
        kcfg.data.min_range = min_range
        kcfg.data.deskew = False
        kcfg.mapping.voxel_size = cfg.voxel_size
        kcfg.mapping.max_points_per_voxel = cfg.max_points_per_voxel
        kcfg.adaptive_threshold.initial_threshold = cfg.initial_threshold
        kcfg.adaptive_threshold.min_motion_th = cfg.min_motion_th
        kcfg.registration.convergence_criterion = cfg.icp_convergence
        kcfg.registration.max_num_iterations = cfg.icp_max_iterations
        # one thread: KISS-ICP sums its normal equations with a parallel reduction whose
        # order depends on scheduling, so two runs would differ in the last digits
        kcfg.registration.max_num_threads = 1
        self.kcfg, self.cfg = kcfg, cfg
        self.registration = get_registration(kcfg)
        self.T_imu_lidar = T_imu_lidar
        self.imu = imu if imu is not None and len(imu) > 1 else None
        self.reset()

    def reset(self) -> None:
        """Start again from an empty local map (its poses are in a new frame from here on);
        nothing of the state before is kept, so a restart gives the same steps however far
        the front end had run ahead."""
        from kiss_icp.mapping import get_voxel_hash_map
        from kiss_icp.threshold import get_threshold_estimator

        self.last_dt = 0.1
        self.local_map = get_voxel_hash_map(self.kcfg)
        self.threshold = get_threshold_estimator(self.kcfg)
        self.last_pose = np.eye(4)
        self.last_delta = np.eye(4)
        self.last_stamp: float | None = None

    def velocities(self) -> tuple[FloatArray, FloatArray]:
        """Body velocity and angular rate of the last step (constant-velocity model)."""
        dt = max(self.last_dt, 1e-3)
        return self.last_delta[:3, 3] / dt, so3_log(self.last_delta[:3, :3]) / dt

    def prediction(self, stamp: float) -> FloatArray:
        """Relative motion from the last registered instant to ``stamp``: constant velocity,
        gyro rotation if any."""
        if self.last_stamp is None:
            return np.eye(4)
        dt = stamp - self.last_stamp
        v, w = self.velocities()
        from scipy.spatial.transform import Rotation

        R = rotation_between(self.imu, self.last_stamp, stamp) if self.imu is not None else None
        return pose_matrix(R if R is not None else Rotation.from_rotvec(w * dt).as_matrix(), v * dt)

    def step(self, stamp: float, points: FloatArray, times: FloatArray) -> FrontEndStep:
        """Register one sweep (LiDAR-frame points within range, seconds from ``stamp``)."""
        from kiss_icp.voxelization import voxel_down_sample

        v, w = self.velocities()
        t_max = float(times.max()) if len(times) else 0.0
        if self.cfg.deskew:
            body = deskew(points, times, stamp, self.T_imu_lidar, v, w, self.imu)
        else:
            body = points @ self.T_imu_lidar[:3, :3].T + self.T_imu_lidar[:3, 3]
        # register the scan referred to mid-sweep (see deskew.py), report the start pose
        t_mid = 0.5 * t_max if self.cfg.deskew else 0.0
        M_inv = np.linalg.inv(sweep_motion(stamp, t_mid, v, w, self.imu))
        body_mid = body @ M_inv[:3, :3].T + M_inv[:3, 3]
        vs = self.kcfg.mapping.voxel_size
        frame = voxel_down_sample(body_mid, vs * 0.5)
        source = voxel_down_sample(frame, vs * 1.5)
        if len(source) > self.cfg.max_source_points:
            pick = np.linspace(0, len(source) - 1, self.cfg.max_source_points).astype(np.int64)
            source = source[pick]
        sigma = self.threshold.get_threshold()
        guess = self.last_pose @ self.prediction(stamp + t_mid)
        new_pose = self.registration.align_points_to_map(
            points=source,
            voxel_map=self.local_map,
            initial_guess=guess,
            max_correspondance_distance=3 * sigma,
            kernel=sigma,
        )
        self.threshold.update_model_deviation(np.linalg.inv(guess) @ new_pose)
        self.local_map.update(frame, new_pose)
        if self.last_stamp is not None:
            self.last_dt = stamp + t_mid - self.last_stamp
        self.last_delta = np.linalg.inv(self.last_pose) @ new_pose
        self.last_pose = new_pose
        self.last_stamp = stamp + t_mid  # time of last_pose (mid-sweep)
        return FrontEndStep(new_pose @ M_inv, v, w)
