"""The offset between the IMU's and the LiDAR's clocks, from how much the sensor turned.

Between two scans the LiDAR odometry turns by an angle theta_k; the gyro, integrated over the
same interval of its own clock, turns by phi_k(o) when its stamps run ``o`` s ahead of the
LiDAR's (imu_stamp = lidar_time + o). The rotation *angle* does not depend on the frame it
is expressed in, so the LiDAR->IMU extrinsic need not be known, nor the gyro bias be small
next to the rates of a moving sensor. ``o`` minimises sum_k (theta_k - phi_k(o))^2 over a
grid of 1 ms in [-search, search] and then 0.05 ms around the best; the pairs that disagree
most (beyond 3 median absolute deviations at the coarse optimum: a failed registration) are
left out, and so are still pairs. The estimate is only reported as observable when the
sensor turned enough and the cost has a clear minimum (the cost 20 ms away is at least 1.5x
the minimum); its standard error follows from the residual and the slope of phi in o.

Small-angle approximation: phi is the norm of the integrated rate vector; over 0.1 s at
1 rad/s the error is below 1e-3 of the angle.
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import asdict, dataclass

import numpy as np

from paloc.io.types import ImuData

MIN_RATE = 0.1  # rad/s: rms turn rate below which the offset is not observable
STILL = 0.05  # rad/s: scan pairs turning slower than this are left out
CLEAR = 1.5  # cost ratio 20 ms from the minimum that counts as a clear minimum


@dataclass
class TimeOffset:
    offset: float | None  # s the IMU stamps are ahead (input.imu_time_offset)
    pairs: int
    rms_residual: float | None  # rad, per scan pair, at the optimum
    std: float | None  # s, standard error from the residual and the cost's slope
    rms_rate: float  # rad/s, how much the sensor turned
    contrast: float | None  # cost 20 ms away / minimum cost
    observable: bool
    search: float

    def to_dict(self) -> dict:
        return asdict(self)

    @property
    def label(self) -> str:
        if self.offset is None or not self.observable:
            why = f"rms turn rate {self.rms_rate:.3f} rad/s over {self.pairs} scan pairs"
            return f"not observable ({why})"
        return (
            f"{self.offset * 1e3:+.1f} ms (IMU stamps ahead of the LiDAR's; from "
            f"{self.pairs} scan pairs, +-{self.std * 1e3:.1f} ms, residual "
            f"{self.rms_residual * 1e3:.2f} mrad, "
            f"contrast {self.contrast:.1f}x)"
        )


def _integrated_rate(imu: ImuData) -> np.ndarray:
    """(M, 3) integral of the gyro rate from the first sample (trapezoids)."""
    steps = 0.5 * (imu.gyr[1:] + imu.gyr[:-1]) * np.diff(imu.t)[:, None]
    return np.vstack([np.zeros((1, 3)), np.cumsum(steps, axis=0)])


def gyro_angles(imu: ImuData, t0: np.ndarray, t1: np.ndarray) -> np.ndarray:
    """Angle turned over each [t0_k, t1_k] (IMU clock) by the integrated gyro."""
    cum = _integrated_rate(imu)
    at = lambda t: np.stack([np.interp(t, imu.t, cum[:, i]) for i in range(3)], axis=-1)  # noqa: E731
    return np.linalg.norm(at(t1) - at(t0), axis=-1)


def estimate_time_offset(
    stamps: np.ndarray, angles: np.ndarray, imu: ImuData, search: float = 0.2
) -> TimeOffset:
    """``stamps`` (K,) LiDAR scan times; ``angles`` (K-1,) odometry angle between scans k, k+1."""
    stamps, angles = np.asarray(stamps, float), np.asarray(angles, float)
    t0, t1 = stamps[:-1], stamps[1:]
    inside = (t0 - search >= imu.t[0]) & (t1 + search <= imu.t[-1]) & np.isfinite(angles)
    t0, t1, theta = t0[inside], t1[inside], angles[inside]
    rms_rate = float(np.sqrt(np.mean((theta / (t1 - t0)) ** 2))) if theta.size else 0.0
    # still intervals carry no timing, only the noise floor of both angles (which is biased:
    # a norm is never negative)
    turning = theta / (t1 - t0) >= STILL
    t0, t1, theta = t0[turning], t1[turning], theta[turning]
    if theta.size < 10:
        return TimeOffset(None, int(theta.size), None, None, rms_rate, None, False, search)

    def residuals(offsets: np.ndarray, keep: np.ndarray) -> np.ndarray:
        o = offsets[:, None]
        return gyro_angles(imu, t0[keep] + o, t1[keep] + o) - theta[keep]

    keep = np.ones(theta.size, bool)
    coarse = np.arange(-search, search + 1e-12, 1e-3)
    cost = np.sum(residuals(coarse, keep) ** 2, axis=1)
    best = coarse[np.argmin(cost)]
    r = residuals(np.array([best]), keep)[0]
    mad = np.median(np.abs(r - np.median(r))) + 1e-9
    keep = np.abs(r - np.median(r)) <= 3 * 1.4826 * mad
    fine = best + np.arange(-2e-3, 2e-3 + 1e-12, 5e-5)
    cost_fine = np.sum(residuals(fine, keep) ** 2, axis=1)
    offset = float(fine[np.argmin(cost_fine)])
    minimum = float(cost_fine.min())
    around = np.sum(residuals(np.array([offset - 0.02, offset + 0.02]), keep) ** 2, axis=1)
    contrast = float(around.min() / max(minimum, 1e-18))
    n = int(keep.sum())
    rms = float(np.sqrt(minimum / n))
    slope = np.diff(residuals(np.array([offset - 1e-3, offset + 1e-3]), keep), axis=0)[0] / 2e-3
    std = rms / max(float(np.sqrt(np.sum(slope**2))), 1e-12)
    observable = rms_rate >= MIN_RATE and contrast >= CLEAR
    return TimeOffset(offset, n, rms, std, rms_rate, contrast, observable, search)


def rotation_angles(poses: Iterable[np.ndarray]) -> np.ndarray:
    """Angle between consecutive 4x4 poses."""
    Rs = np.asarray([p[:3, :3] for p in poses])
    rel = np.einsum("nji,njk->nik", Rs[:-1], Rs[1:])
    cos = np.clip((np.trace(rel, axis1=1, axis2=2) - 1) / 2, -1.0, 1.0)
    return np.arccos(cos)


def odometry_angles(reader, cfg, max_scans: int = 150) -> tuple[np.ndarray, np.ndarray]:
    """Scan stamps and odometry turn angles of the first ``max_scans`` scans, from the
    LiDAR alone (KISS-ICP without the IMU, so that its timing cannot leak in)."""
    from paloc.engine.odometry import KissOdometry

    odom = KissOdometry(
        cfg.odometry,
        np.eye(4),
        cfg.input.min_range,
        cfg.input.max_range,
        None,
        cfg.input.max_points,
    )
    stamps, poses = [], []
    for scan in reader.scans():
        if len(scan) < cfg.input.min_points:
            continue
        step = odom.step(scan)
        stamps.append(scan.stamp)
        poses.append(step.T)
        if len(stamps) == max_scans:
            break
    if len(poses) < 2:
        return np.asarray(stamps), np.zeros(0)
    return np.asarray(stamps), rotation_angles(poses)
