"""IMU preintegration between consecutive LiDAR frames, and the bias random walk.

The body frame is the IMU, the world is the prior map, taken as levelled (z up), so gravity is
(0, 0, -g) in the world. Each frame pair gets an ImuFactor on the bias state of the earlier
frame's bias interval; consecutive bias states are linked by the random walk over their
interval (``bias_link_sigmas``). One bias state per ``imu.bias_interval`` seconds instead of
per frame (CombinedImuFactor) lets the link carry the sensor's true walk: a link is floored
(``imu.acc_link_sigma_min``, ``gyr_link_sigma_min``), since a navigation-grade gyro walk over
0.1 s gives it an information of ~1e13 and ISAM2's Cholesky then reports an indeterminate
system, and over 1 s the STIM300's accelerometer walk (3.7e-5) is above its floor.
"""

from __future__ import annotations

import gtsam
import numpy as np

from paloc.engine.config import ImuConfig
from paloc.io.types import ImuData


def preintegration_params(cfg: ImuConfig) -> gtsam.PreintegrationParams:
    p = gtsam.PreintegrationParams.MakeSharedU(cfg.gravity)
    p.setAccelerometerCovariance(np.eye(3) * cfg.acc_noise**2)
    p.setGyroscopeCovariance(np.eye(3) * cfg.gyr_noise**2)
    p.setIntegrationCovariance(np.eye(3) * cfg.integration_sigma**2)
    return p


def bias_link_sigmas(cfg: ImuConfig, seconds: float) -> np.ndarray:
    """Sigmas [acc x3, gyro x3] of the bias change over ``seconds`` (random walk, floored)."""
    root = np.sqrt(max(seconds, 1e-3))
    acc = max(cfg.acc_bias_walk * root, cfg.acc_link_sigma_min)
    gyr = max(cfg.gyr_bias_walk * root, cfg.gyr_link_sigma_min)
    return np.array([acc] * 3 + [gyr] * 3)


def preintegrate(
    params: gtsam.PreintegrationParams,
    imu: ImuData,
    t0: float,
    t1: float,
    bias: gtsam.imuBias.ConstantBias,
    max_gap: float = 0.05,
) -> gtsam.PreintegratedImuMeasurements | None:
    """Integrate samples over [t0, t1] (zero-order hold, clipped at both ends); None when the
    IMU has a gap longer than ``max_gap`` s in the interval (dropped messages: holding one
    sample over the gap would integrate a made-up motion)."""
    i0 = max(int(np.searchsorted(imu.t, t0, side="right")) - 1, 0)
    i1 = int(np.searchsorted(imu.t, t1, side="left"))
    if i1 <= i0 or imu.t[i0] > t0 + max_gap or imu.t[min(i1, len(imu) - 1)] < t1 - max_gap:
        return None
    ts = np.concatenate([[t0], imu.t[i0 + 1 : i1], [t1]])
    dts = np.diff(ts)
    if dts.max() > max_gap:
        return None
    pim = gtsam.PreintegratedImuMeasurements(params, bias)
    for k, dt in enumerate(dts):
        if dt > 1e-6:
            pim.integrateMeasurement(imu.acc[i0 + k], imu.gyr[i0 + k], float(dt))
    return pim if pim.deltaTij() > 0 else None
