"""The offset between the IMU's and the LiDAR's clocks, from how much the sensor turned.

Over a window of scans the LiDAR odometry turns by an angle theta_k; the gyro, integrated over
the same interval of its own clock, turns by phi_k(o) when its stamps run ``o`` s ahead of the
LiDAR's (imu_stamp = lidar_time + o). The rotation *angle* does not depend on the frame it
is expressed in, so the LiDAR->IMU extrinsic need not be known, nor the gyro bias be small
next to the rates of a moving sensor. ``o`` minimises sum_k (theta_k - phi_k(o))^2 over a
grid of 1 ms in [-search, search] and then 0.05 ms around the best; the pairs that disagree
most (beyond 3 median absolute deviations at the coarse optimum: a failed registration) are
left out, and so are still pairs.

Windows, not consecutive scans: a scan-to-map odometry's rotation error is an error of each
pose, not of each step, so the angle between scans k and k+W carries the same error as the one
between k and k+1 while the timing signal (the change of the turn rate between the window's
ends) grows with W. On KISS-ICP's poses of simulated handheld walks, steps of one scan put the
optimum up to 6 ms off with a cost nearly flat in ``o``; windows of 0.5 s gave 1-2 ms.

The standard error follows from the residual and the slope of phi in o, inflated by the square
root of the window's length in scans (overlapping windows share their errors). The estimate is
reported as observable when the sensor turned enough and the standard error is small; the
contrast (the cost 20 ms away over the minimum) is reported too.

Small-angle approximation: phi is the norm of the integrated rate vector; over 0.5 s at
1 rad/s the error is below 1e-2 of the angle, the same at every offset.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

from paloc.core.arrays import BoolArray, FloatArray, IntArray
from paloc.io.types import ImuData

if TYPE_CHECKING:
    from paloc.engine.config import EngineConfig
    from paloc.io.bag_reader import SequenceReader

MIN_RATE = 0.1  # rad/s: rms turn rate below which the offset is not observable
STILL = 0.05  # rad/s: scan pairs turning slower than this are left out
MAX_STD = 5e-3  # s: standard error above which the offset is not observable
WINDOW = 0.5  # s: odometry angles are taken between scans this far apart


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

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)

    @property
    def label(self) -> str:
        if self.offset is None or not self.observable:
            why = f"rms turn rate {self.rms_rate:.3f} rad/s over {self.pairs} scan pairs"
            return f"not observable ({why})"
        # an observable offset has all of its statistics
        assert self.std is not None and self.rms_residual is not None
        return (
            f"{self.offset * 1e3:+.1f} ms (IMU stamps ahead of the LiDAR's; from "
            f"{self.pairs} scan pairs, +-{self.std * 1e3:.1f} ms, residual "
            f"{self.rms_residual * 1e3:.2f} mrad, "
            f"contrast {self.contrast:.1f}x)"
        )


def _integrated_rate(imu: ImuData) -> FloatArray:
    """(M, 3) integral of the gyro rate from the first sample (trapezoids)."""
    steps = 0.5 * (imu.gyr[1:] + imu.gyr[:-1]) * np.diff(imu.t)[:, None]
    cum: FloatArray = np.vstack([np.zeros((1, 3)), np.cumsum(steps, axis=0)])
    return cum


def gyro_angles(imu: ImuData, t0: FloatArray, t1: FloatArray) -> FloatArray:
    """Angle turned over each [t0_k, t1_k] (IMU clock) by the integrated gyro."""
    cum = _integrated_rate(imu)

    def at(t: FloatArray) -> FloatArray:
        return np.stack([np.interp(t, imu.t, cum[:, i]) for i in range(3)], axis=-1)

    angles: FloatArray = np.linalg.norm(at(t1) - at(t0), axis=-1)
    return angles


def window_pairs(stamps: FloatArray, window: float) -> tuple[IntArray, IntArray]:
    """Index pairs (k, k + W) of scans ``window`` s apart (W from the median scan period)."""
    period = float(np.median(np.diff(stamps))) if len(stamps) > 1 else window
    steps = max(1, int(round(window / max(period, 1e-6))))
    first = np.arange(max(len(stamps) - steps, 0))
    return first, first + steps


def estimate_time_offset(
    stamps: FloatArray,
    rotations: FloatArray,
    imu: ImuData,
    search: float = 0.2,
    window: float = WINDOW,
) -> TimeOffset:
    """``stamps`` (K,) LiDAR scan times; ``rotations`` (K, 3, 3) odometry orientations."""
    stamps = np.asarray(stamps, float)
    i, j = window_pairs(stamps, window)
    steps = int(j[0] - i[0]) if len(i) else 1
    t0, t1 = stamps[i], stamps[j]
    angles = rotation_angles(np.asarray(rotations)[i], np.asarray(rotations)[j])
    inside = (t0 - search >= imu.t[0]) & (t1 + search <= imu.t[-1]) & np.isfinite(angles)
    t0, t1, theta = t0[inside], t1[inside], angles[inside]
    rms_rate = float(np.sqrt(np.mean((theta / (t1 - t0)) ** 2))) if theta.size else 0.0
    # still intervals carry no timing, only the noise floor of both angles (which is biased:
    # a norm is never negative)
    turning = theta / (t1 - t0) >= STILL
    t0, t1, theta = t0[turning], t1[turning], theta[turning]
    if theta.size < 10:
        return TimeOffset(None, int(theta.size), None, None, rms_rate, None, False, search)

    def residuals(offsets: FloatArray, keep: BoolArray) -> FloatArray:
        o = offsets[:, None]
        r: FloatArray = gyro_angles(imu, t0[keep] + o, t1[keep] + o) - theta[keep]
        return r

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
    std = np.sqrt(steps) * rms / max(float(np.sqrt(np.sum(slope**2))), 1e-12)
    observable = rms_rate >= MIN_RATE and std <= MAX_STD
    return TimeOffset(offset, n, rms, float(std), rms_rate, contrast, observable, search)


def rotation_angles(R0: FloatArray, R1: FloatArray) -> FloatArray:
    """Angle of the rotation from each R0 to the R1 beside it ((N, 3, 3) each)."""
    rel = np.einsum("nji,njk->nik", R0, R1)
    cos = np.clip((np.trace(rel, axis1=1, axis2=2) - 1) / 2, -1.0, 1.0)
    angles: FloatArray = np.arccos(cos)
    return angles


def odometry_rotations(
    reader: SequenceReader, cfg: EngineConfig, max_scans: int = 150
) -> tuple[FloatArray, FloatArray]:
    """Scan stamps and odometry orientations of the first ``max_scans`` scans, from the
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
    stamps: list[float] = []
    rotations: list[FloatArray] = []
    for scan in reader.scans():
        if len(scan) < cfg.input.min_points:
            continue
        stamps.append(scan.stamp)
        rotations.append(odom.step(scan).T[:3, :3])
        if len(stamps) == max_scans:
            break
    return np.asarray(stamps), np.asarray(rotations).reshape(-1, 3, 3)
