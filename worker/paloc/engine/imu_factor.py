"""IMU preintegration between consecutive LiDAR frames, and the bias random walk.

The body frame is the IMU, the world is the prior map, taken as levelled (z up), so gravity is
(0, 0, -g) in the world. Each frame pair gets an ImuFactor on the bias state of the earlier
frame's bias interval; consecutive bias states are linked by the random walk over their
interval (``bias_link_sigmas``). One bias state per ``imu.bias_interval`` seconds instead of
per frame (CombinedImuFactor) lets the link carry the sensor's true walk: a link is floored
(``imu.acc_link_sigma_min``, ``gyr_link_sigma_min``), since a navigation-grade gyro walk over
0.1 s gives it an information of ~1e13 and ISAM2's Cholesky then reports an indeterminate
system, and over 1 s the STIM300's accelerometer walk (3.7e-5) is above its floor.

A sample the outlier detection flagged (``imu_outliers``: saturated, or an impact spike
replaced by its local level) is integrated as off by ``imu.outlier_acc_sigma`` (20 m/s^2) /
``outlier_gyr_sigma`` (2 rad/s) instead of the white noise, so that the factor of an interval
with such samples is weaker and the map factor and the odometry outweigh it there. A clipped
vibration reads 4.7 m/s^2 off on every sample of a 1 s burst, 0.47 m/s per frame: at
20 m/s^2 a sample the run tracks through it; at 2.3 m/s^2 (100 times the simulated STIM300's
noise density) the map factors' robust kernel gave way to the IMU and tracking was lost.
"""

from __future__ import annotations

import gtsam
import numpy as np

from paloc.core.arrays import FloatArray
from paloc.engine.config import ImuConfig
from paloc.engine.imu_outliers import ImuOutliers
from paloc.io.types import ImuData


def preintegration_params(cfg: ImuConfig) -> gtsam.PreintegrationParams:
    p = gtsam.PreintegrationParams.MakeSharedU(cfg.gravity)
    p.setAccelerometerCovariance(np.eye(3) * cfg.acc_noise**2)
    p.setGyroscopeCovariance(np.eye(3) * cfg.gyr_noise**2)
    p.setIntegrationCovariance(np.eye(3) * cfg.integration_sigma**2)
    return p


def bias_link_sigmas(cfg: ImuConfig, seconds: float) -> FloatArray:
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
    outliers: ImuOutliers | None = None,
    cfg: ImuConfig | None = None,
) -> gtsam.PreintegratedImuMeasurements | None:
    """Integrate samples over [t0, t1] (zero-order hold, clipped at both ends); None when the
    IMU has a gap longer than ``max_gap`` s in the interval (dropped messages: holding one
    sample over the gap would integrate a made-up motion). With ``outliers`` and ``cfg``, a
    flagged sample's value is taken as off by ``outlier_acc_sigma`` / ``outlier_gyr_sigma``."""
    i0 = max(int(np.searchsorted(imu.t, t0, side="right")) - 1, 0)
    i1 = int(np.searchsorted(imu.t, t1, side="left"))
    if i1 <= i0 or imu.t[i0] > t0 + max_gap or imu.t[min(i1, len(imu) - 1)] < t1 - max_gap:
        return None
    ts = np.concatenate([[t0], imu.t[i0 + 1 : i1], [t1]])
    dts = np.diff(ts)
    if dts.max() > max_gap:
        return None
    acc_bad = gyr_bad = None
    if outliers is not None and cfg is not None:
        steps = slice(i0, i0 + len(dts))
        acc_bad, gyr_bad = outliers.acc[steps], outliers.gyr[steps]
        if acc_bad.any() or gyr_bad.any():
            params = preintegration_params(cfg)  # the interval's own: changed per sample
        else:
            acc_bad = gyr_bad = None
    pim = gtsam.PreintegratedImuMeasurements(params, bias)
    inflated = False
    for k, dt in enumerate(dts):
        if dt <= 1e-6:
            continue
        if acc_bad is not None and gyr_bad is not None and (acc_bad[k] or gyr_bad[k] or inflated):
            assert cfg is not None  # the flags are looked at only with a config
            inflated = bool(acc_bad[k] or gyr_bad[k])
            _noise(params, cfg, float(dt), bool(acc_bad[k]), bool(gyr_bad[k]))
        pim.integrateMeasurement(imu.acc[i0 + k], imu.gyr[i0 + k], float(dt))
    if inflated:
        assert cfg is not None  # inflated only by the flags
        _noise(params, cfg, 1.0, False, False)  # what was integrated stays in the PIM
    return pim if pim.deltaTij() > 0 else None


def _noise(
    p: gtsam.PreintegrationParams, cfg: ImuConfig, dt: float, acc_bad: bool, gyr_bad: bool
) -> None:
    """The noise of the next sample (held ``dt`` s): a flagged sensor's value is off by
    ``cfg.outlier_acc_sigma`` / ``outlier_gyr_sigma`` (gtsam takes a density: sigma^2 dt)."""
    acc = max(cfg.acc_noise**2, cfg.outlier_acc_sigma**2 * dt) if acc_bad else cfg.acc_noise**2
    gyr = max(cfg.gyr_noise**2, cfg.outlier_gyr_sigma**2 * dt) if gyr_bad else cfg.gyr_noise**2
    p.setAccelerometerCovariance(np.eye(3) * acc)
    p.setGyroscopeCovariance(np.eye(3) * gyr)
