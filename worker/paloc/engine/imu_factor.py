"""IMU preintegration between consecutive LiDAR frames (gtsam CombinedImuFactor).

The body frame is the IMU, the world is the prior map, taken as levelled (z up), so gravity is
(0, 0, -g) in the world. Bias random walk lives in the combined factor, so no separate bias
between factors are needed.
"""

from __future__ import annotations

import gtsam
import numpy as np

from paloc.engine.config import ImuConfig
from paloc.io.types import ImuData

# Bias random-walk floors: a navigation-grade walk (STIM300: 6.5e-7 rad/s^2/sqrt(Hz)) gives the
# B(k)-B(k+1) link an information of ~1e13 per 0.1 s, and ISAM2's Cholesky then reports an
# indeterminate system. The floors are still far below what the graph can resolve.
ACC_BIAS_WALK_MIN = 1e-4
GYR_BIAS_WALK_MIN = 1e-5


def preintegration_params(cfg: ImuConfig) -> gtsam.PreintegrationCombinedParams:
    p = gtsam.PreintegrationCombinedParams.MakeSharedU(cfg.gravity)
    p.setAccelerometerCovariance(np.eye(3) * cfg.acc_noise**2)
    p.setGyroscopeCovariance(np.eye(3) * cfg.gyr_noise**2)
    p.setIntegrationCovariance(np.eye(3) * cfg.integration_sigma**2)
    p.setBiasAccCovariance(np.eye(3) * max(cfg.acc_bias_walk, ACC_BIAS_WALK_MIN) ** 2)
    p.setBiasOmegaCovariance(np.eye(3) * max(cfg.gyr_bias_walk, GYR_BIAS_WALK_MIN) ** 2)
    return p


def preintegrate(
    params: gtsam.PreintegrationCombinedParams,
    imu: ImuData,
    t0: float,
    t1: float,
    bias: gtsam.imuBias.ConstantBias,
) -> gtsam.PreintegratedCombinedMeasurements | None:
    """Integrate samples over [t0, t1] (zero-order hold, clipped at both ends)."""
    i0 = max(int(np.searchsorted(imu.t, t0, side="right")) - 1, 0)
    i1 = int(np.searchsorted(imu.t, t1, side="left"))
    if i1 <= i0 or imu.t[i0] > t0 + 0.05 or imu.t[min(i1, len(imu) - 1)] < t1 - 0.05:
        return None
    ts = np.concatenate([[t0], imu.t[i0 + 1 : i1], [t1]])
    dts = np.diff(ts)
    pim = gtsam.PreintegratedCombinedMeasurements(params, bias)
    for k, dt in enumerate(dts):
        if dt > 1e-6:
            pim.integrateMeasurement(imu.acc[i0 + k], imu.gyr[i0 + k], float(dt))
    return pim if pim.deltaTij() > 0 else None


def make_imu_factor(keys: tuple[int, int, int, int, int, int], pim) -> gtsam.CombinedImuFactor:
    xi, vi, xj, vj, bi, bj = keys
    return gtsam.CombinedImuFactor(xi, vi, xj, vj, bi, bj, pim)
