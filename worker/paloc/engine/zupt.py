"""Zero-velocity detection: IMU statistics and front-end motion must both say "still".

Either source alone misleads: the IMU is quiet on a smooth constant-velocity glide, and
odometry drifts by millimetres when the scene is dynamic. A frame is stationary when the
specific-force magnitude and the gyro are quiet over the frame interval AND the odometry moved
less than a few mm / mrad. Without an IMU the odometry test decides alone.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from paloc.engine.config import ZuptConfig
from paloc.io.types import ImuData


@dataclass
class ZuptDecision:
    stationary: bool
    imu_still: bool | None  # None: no IMU samples in the interval
    odom_still: bool
    acc_mean: np.ndarray | None  # mean specific force (body) over the interval, for NG


def detect(
    cfg: ZuptConfig, imu: ImuData | None, delta: np.ndarray, free: np.ndarray | None = None
) -> ZuptDecision:
    """``imu``: samples of the frame interval; ``delta``: odometry relative pose (4x4);
    ``free`` (6, d): tangent directions where this scan is degenerate. The front end slides
    along those even when still, so its motion is only tested in the other directions."""
    import gtsam

    xi = gtsam.Pose3.Logmap(gtsam.Pose3(delta))
    if free is not None and free.size:
        Q, _ = np.linalg.qr(free)
        xi = xi - Q @ (Q.T @ xi)
    rot = float(np.linalg.norm(xi[:3]))
    trans = float(np.linalg.norm(xi[3:]))
    odom_still = trans < cfg.odom_trans and rot < cfg.odom_rot
    imu_still = None
    acc_mean = None
    if imu is not None and len(imu) >= 3:
        acc_norm = np.linalg.norm(imu.acc, axis=1)
        gyr_norm = np.linalg.norm(imu.gyr, axis=1)
        imu_still = bool(
            acc_norm.std() < cfg.acc_std
            and gyr_norm.mean() < cfg.gyr_mean
            and imu.gyr.std(axis=0).max() < cfg.gyr_std
        )
        acc_mean = imu.acc.mean(axis=0)
    stationary = cfg.enabled and odom_still and (imu_still is None or imu_still)
    return ZuptDecision(stationary, imu_still, odom_still, acc_mean)


class StopTracker:
    """Declares a stop only after ``min_frames`` consecutive still frames.

    A single frame can look still at the very start of a motion (the IMU is quiet while the
    acceleration ramps up, the odometry moved less than its jitter); a zero-velocity factor
    there pins a moving state with a 1 mm/s sigma, the attitude and bias absorb the
    contradiction, and the IMU chain then drifts away from the map. Requiring a short run of
    still frames removes those isolated detections; the frames of the run are released together
    once it is long enough, so a real stop loses no factor.
    """

    def __init__(self, min_frames: int):
        self.min_frames = max(int(min_frames), 1)
        self.pending: list[tuple[int, ZuptDecision]] = []
        self.active = False

    def push(self, k: int, decision: ZuptDecision) -> list[tuple[int, ZuptDecision]]:
        """Frames (index, decision) that get ZV/NM/NG now."""
        if not decision.stationary:
            self.pending.clear()
            self.active = False
            return []
        if self.active:
            return [(k, decision)]
        self.pending.append((k, decision))
        if len(self.pending) < self.min_frames:
            return []
        released, self.pending, self.active = self.pending, [], True
        return released
