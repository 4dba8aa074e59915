"""Front-end LiDAR odometry, loosely coupled to the graph: relative poses + deskewed scans.

``KissOdometry`` is KISS-ICP's registration, adaptive threshold and voxel-hash local map
(the ``kiss_icp`` package) driven with our own deskewing (IMU rotation + constant velocity,
``deskew.py``) and an IMU-rotated prediction, all in the body (IMU) frame so the poses are
body poses. ``ExternalOdometry`` replays odometry recorded in the bag instead.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from paloc.core.geometry import pose_from_quaternion, pose_matrix, so3_log
from paloc.engine.config import OdometryConfig
from paloc.engine.deskew import deskew, rotation_between, sweep_motion
from paloc.engine.imu_motion import ImuMotion
from paloc.io.types import ImuData, Scan


@dataclass
class OdometryStep:
    stamp: float
    T: np.ndarray  # 4x4 body pose in the odometry frame at ``stamp`` (sweep start)
    points: np.ndarray  # deskewed scan, body frame at ``stamp`` (float64)


class KissOdometry:
    """KISS-ICP scan-to-local-map ICP on body-frame, motion-compensated scans."""

    def __init__(
        self,
        cfg: OdometryConfig,
        T_imu_lidar: np.ndarray,
        min_range: float,
        max_range: float,
        imu: ImuData | None = None,
        max_points: int = 40_000,
    ):
        from kiss_icp.config import KISSConfig
        from kiss_icp.mapping import get_voxel_hash_map
        from kiss_icp.registration import get_registration
        from kiss_icp.threshold import get_threshold_estimator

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
        self.kcfg = kcfg
        self.cfg = cfg
        self.registration = get_registration(kcfg)
        self.local_map = get_voxel_hash_map(kcfg)
        self.threshold = get_threshold_estimator(kcfg)
        self.T_imu_lidar = T_imu_lidar
        self.imu = imu if imu is not None and len(imu) > 1 else None
        self.min_range, self.max_range = min_range, max_range
        self.max_points = max_points
        self.velocity_hint: np.ndarray | None = None
        self.imu_state: tuple | None = None
        self.last_pose = np.eye(4)
        self.last_delta = np.eye(4)
        self.last_stamp: float | None = None
        self.last_dt = 0.1

    def reset(self) -> None:
        """Start again from an empty local map (its poses are in a new frame from here on):
        after the front end disagreed with the IMU several frames in a row, its local map
        holds scans registered at wrong poses and every later registration would inherit
        them."""
        from kiss_icp.mapping import get_voxel_hash_map
        from kiss_icp.threshold import get_threshold_estimator

        self.local_map = get_voxel_hash_map(self.kcfg)
        self.threshold = get_threshold_estimator(self.kcfg)
        self.last_pose = np.eye(4)
        self.last_delta = np.eye(4)
        self.last_stamp = None

    def _velocities(self, for_deskew: bool = False) -> tuple[np.ndarray, np.ndarray]:
        dt = max(self.last_dt, 1e-3)
        v = self.last_delta[:3, 3] / dt
        if for_deskew and self.velocity_hint is not None:
            v = self.velocity_hint
        return v, so3_log(self.last_delta[:3, :3]) / dt

    def set_velocity(self, v_body: np.ndarray | None) -> None:
        """Body-frame velocity from the back end (IMU + map), used for the next deskew instead
        of the front end's own: where the scan is degenerate the front end's velocity is wrong
        along the degenerate axis, and a wrong deskew velocity shifts the scan the map factor
        registers (1.25 m/s walking: 0.3 m/s error = 1.5 cm). The registration's prediction
        keeps the front end's own velocity: feeding the back end's in would make the odometry
        echo the back end's estimate along exactly the axis nothing else observes."""
        self.velocity_hint = None if v_body is None else np.asarray(v_body, dtype=float)

    def set_imu_state(
        self,
        stamp: float,
        velocity_body: np.ndarray,
        gravity_body: np.ndarray,
        acc_bias: np.ndarray,
        gyr_bias: np.ndarray,
    ) -> None:
        """The back end's state at ``stamp``: the next sweep is deskewed by propagating it
        through the IMU samples (``imu_motion.py``) instead of a constant velocity."""
        self.imu_state = (stamp, velocity_body, gravity_body, acc_bias, gyr_bias)

    def _imu_motion(self, stamp: float, t_end: float) -> ImuMotion | None:
        if self.imu_state is None or not self.cfg.deskew:
            return None
        t0, v, g, ba, bg = self.imu_state
        if not (t0 <= stamp and t_end - t0 < 1.0):
            return None
        return ImuMotion.propagate(self.imu, t0, t_end, v, g, ba, bg)

    def prediction(self, stamp: float) -> np.ndarray:
        """Relative motion from the last registered instant to ``stamp``: constant velocity,
        gyro rotation if any."""
        if self.last_stamp is None:
            return np.eye(4)
        dt = stamp - self.last_stamp
        v, w = self._velocities()
        from scipy.spatial.transform import Rotation

        R = rotation_between(self.imu, self.last_stamp, stamp) if self.imu is not None else None
        return pose_matrix(R if R is not None else Rotation.from_rotvec(w * dt).as_matrix(), v * dt)

    def frames(self, reader, start: float | None, stop: float | None):
        """(scan, compute-the-step) per sweep; the step runs only for scans that are used."""
        for scan in reader.scans(start=start, stop=stop):
            yield scan, (lambda s=scan: self.step(s))

    def step(self, scan: Scan) -> OdometryStep:
        from kiss_icp.voxelization import voxel_down_sample

        raw = np.asarray(scan.points)
        sq = np.einsum("ij,ij->i", raw, raw)
        keep = np.flatnonzero((sq > self.min_range**2) & (sq < self.max_range**2))
        if len(keep) > self.max_points:  # stride: keeps the beam/time spread of the sweep
            keep = keep[np.linspace(0, len(keep) - 1, self.max_points).astype(np.int64)]
        pts, times = raw[keep].astype(np.float64), scan.times[keep]
        v, w = self._velocities(for_deskew=True)
        t_max = float(times.max()) if len(times) else 0.0
        motion = self._imu_motion(scan.stamp, scan.stamp + t_max)
        if motion is not None:
            lidar_body = pts @ self.T_imu_lidar[:3, :3].T + self.T_imu_lidar[:3, 3]
            body = motion.deskew(lidar_body, times, scan.stamp)
        elif self.cfg.deskew:
            body = deskew(pts, times, scan.stamp, self.T_imu_lidar, v, w, self.imu)
        else:
            body = pts @ self.T_imu_lidar[:3, :3].T + self.T_imu_lidar[:3, 3]
        # register the scan referred to mid-sweep (see deskew.py), report the start pose
        t_mid = 0.5 * t_max if self.cfg.deskew else 0.0
        if motion is not None:
            M = motion.between(scan.stamp, scan.stamp + t_mid)
        else:
            M = sweep_motion(scan.stamp, t_mid, v, w, self.imu)
        M_inv = np.linalg.inv(M)
        body_mid = body @ M_inv[:3, :3].T + M_inv[:3, 3]
        vs = self.kcfg.mapping.voxel_size
        frame = voxel_down_sample(body_mid, vs * 0.5)
        source = voxel_down_sample(frame, vs * 1.5)
        if len(source) > self.cfg.max_source_points:
            pick = np.linspace(0, len(source) - 1, self.cfg.max_source_points).astype(np.int64)
            source = source[pick]
        sigma = self.threshold.get_threshold()
        guess = self.last_pose @ self.prediction(scan.stamp + t_mid)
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
            self.last_dt = scan.stamp + t_mid - self.last_stamp
        self.last_delta = np.linalg.inv(self.last_pose) @ new_pose
        self.last_pose = new_pose
        self.last_stamp = scan.stamp + t_mid  # time of last_pose (mid-sweep)
        return OdometryStep(scan.stamp, new_pose @ M_inv, body)


class ExternalOdometry:
    """Odometry recorded in the bag: nav_msgs/Odometry poses + a registered cloud topic.

    The cloud is taken as already deskewed and in the body frame at its stamp (FAST-LIO's
    ``/cloud_registered_body``); each cloud is paired with the odometry message closest in time.
    """

    def __init__(self, reader, cfg: OdometryConfig, max_gap: float = 0.05):
        from paloc.errors import ConfigError

        if not cfg.odom_topic or not cfg.cloud_topic:
            raise ConfigError(
                "odometry.odom_topic", "external odometry needs odom_topic and cloud_topic"
            )
        stamps, poses = [], []
        for stamp, msg in reader.messages(cfg.odom_topic):
            p, q = msg.pose.pose.position, msg.pose.pose.orientation
            stamps.append(stamp)
            poses.append(pose_from_quaternion([q.x, q.y, q.z, q.w], (p.x, p.y, p.z)))
        if not stamps:
            raise ConfigError("odometry.odom_topic", f"no messages on {cfg.odom_topic}")
        self.stamps = np.asarray(stamps)
        self.poses = np.asarray(poses)
        self.reader = reader
        self.cfg = cfg
        self.max_gap = max_gap

    def reset(self) -> None:
        """Recorded odometry cannot be restarted; its steps stay in one frame."""

    def set_velocity(self, v_body: np.ndarray | None) -> None:
        """The recorded odometry is final; nothing to feed back."""

    def set_imu_state(self, *state) -> None:
        """The recorded clouds are already deskewed."""

    def frames(self, reader=None, start: float | None = None, stop: float | None = None):
        """(cloud, step) for each registered cloud with an odometry message within max_gap."""
        for scan in self.reader.scans(self.cfg.cloud_topic, start, stop):
            i = int(np.argmin(np.abs(self.stamps - scan.stamp)))
            if abs(self.stamps[i] - scan.stamp) > self.max_gap:
                continue
            step = OdometryStep(scan.stamp, self.poses[i], np.asarray(scan.points, np.float64))
            yield scan, (lambda st=step: st)
