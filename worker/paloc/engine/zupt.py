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
