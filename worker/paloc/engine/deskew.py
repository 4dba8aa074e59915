"""Motion compensation: every point of a sweep moved into the body frame at the sweep start.

A point measured at ``stamp + t_i`` in the LiDAR frame is p_b0 = R(t_i) (T_bl p_l) + v t_i,
with R(t) the body rotation since the sweep start (gyro integration when an IMU exists, else
the constant-rate rotation of the previous frame) and v the body velocity of the previous
frame (constant-velocity model, expressed in the body frame at the sweep start). The result
is the scan as it would look from the pose at ``Scan.stamp``, which is the pose we estimate.

Registration itself uses the scan referred to the middle of the sweep (``sweep_motion`` gives
the body motion from the start to that instant): a velocity error then stretches the scan
symmetrically instead of shifting it, so the registered pose does not feed the error back
into the next velocity estimate (referring to the start makes that loop oscillate).
"""

from __future__ import annotations

import numpy as np

from paloc.core.geometry import pose_matrix, rodrigues
from paloc.io.types import ImuData


def _cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Row-wise a x b for (N, 3) arrays (np.cross costs 2-3x more on these sizes)."""
    a0, a1, a2 = a[:, 0], a[:, 1], a[:, 2]
    b0, b1, b2 = b[:, 0], b[:, 1], b[:, 2]
    return np.stack([a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0], axis=1)


class GyroRotations:
    """R(t) (body at t0 -> body at t) on [t0, t1] from piecewise-constant gyro samples.

    Integrated once per sweep at the IMU sample times; any instant inside a sample interval is
    then exact: R(t) = R(t_j) Exp(w_j (t - t_j)). All vectorised, no per-point Python.
    """

    def __init__(self, ts: np.ndarray, omegas: np.ndarray):
        self.ts = ts
        self.omegas = omegas  # (M-1, 3) rate held over [ts[j], ts[j+1])
        steps = rodrigues(omegas * np.diff(ts)[:, None])
        Rs = np.empty((len(ts), 3, 3))
        Rs[0] = np.eye(3)
        for j, step in enumerate(steps):  # ~40 3x3 products per sweep
            Rs[j + 1] = Rs[j] @ step
        self.Rs = Rs
        # the rate of interval j expressed at the sweep start: R_j Exp(w tau) = Exp(R_j w tau) R_j
        self.rates = np.einsum("nij,nj->ni", Rs[:-1], omegas)

    def _split(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Interval index of each instant and the time since that interval's start."""
        t = np.clip(np.atleast_1d(np.asarray(t, dtype=np.float64)), self.ts[0], self.ts[-1])
        j = np.clip(np.searchsorted(self.ts, t, side="right") - 1, 0, len(self.ts) - 2)
        return j, t - self.ts[j]

    def at(self, t: np.ndarray) -> np.ndarray:
        j, tau = self._split(t)
        return self.Rs[j] @ rodrigues(self.omegas[j] * tau[:, None])

    def apply(self, t: np.ndarray, points: np.ndarray, split=None) -> np.ndarray:
        """R(t_i) p_i for many points: q = R_j p, then Exp(a tau) q to second order with
        a = R_j w_j (the angle within a sample interval is a few mrad, error < 1e-8 rad).
        ``split``: ``_split(t)`` when the caller already has it."""
        j, tau = self._split(t) if split is None else split
        q = np.einsum("nij,nj->ni", self.Rs[j], points)
        a = self.rates[j] * tau[:, None]
        aq = _cross(a, q)
        return q + aq + 0.5 * _cross(a, aq)


def gyro_rotations(imu: ImuData, t0: float, t1: float) -> GyroRotations | None:
    """Gyro integration over [t0, t1]; None when the IMU does not cover the interval."""
    intervals = sample_intervals(imu, t0, t1)
    if intervals is None:
        return None
    ts, idx = intervals
    return GyroRotations(ts, imu.gyr[idx])


def sample_intervals(
    imu: ImuData | None, t0: float, t1: float, slack: float = 0.02
) -> tuple[np.ndarray, np.ndarray] | None:
    """[t0, t1] cut at the IMU sample times: the boundaries ``ts`` and, per interval, the index
    of the sample held over it. None when the IMU does not cover the interval."""
    if imu is None or len(imu) < 2 or imu.t[0] > t0 + slack or imu.t[-1] < t1 - slack:
        return None
    i0 = max(int(np.searchsorted(imu.t, t0, side="right")) - 1, 0)
    i1 = int(np.searchsorted(imu.t, t1, side="left"))
    inner = imu.t[i0 + 1 : i1]
    ts = np.concatenate([[t0], inner[(inner > t0) & (inner < t1)], [t1]])
    if ts[-1] <= ts[0]:
        return None
    idx = np.clip(np.searchsorted(imu.t, ts[:-1], side="right") - 1, 0, len(imu) - 1)
    return ts, idx


def rotation_between(imu: ImuData, t0: float, t1: float) -> np.ndarray | None:
    """R(body t0 -> body t1) from the gyro, 3x3, or None without IMU coverage."""
    rots = gyro_rotations(imu, t0, t1)
    return None if rots is None else rots.Rs[-1]


def sweep_motion(
    stamp: float, t: float, velocity: np.ndarray, omega: np.ndarray, imu: ImuData | None
) -> np.ndarray:
    """4x4 body motion from the sweep start to ``stamp + t`` (same model as ``deskew``)."""
    R = rotation_between(imu, stamp, stamp + t) if imu is not None and t > 0 else None
    if R is None:
        R = rodrigues(t * np.asarray(omega, float))[0]
    return pose_matrix(R, t * np.asarray(velocity, float))


def deskew(
    points_lidar: np.ndarray,
    times: np.ndarray,
    stamp: float,
    T_imu_lidar: np.ndarray,
    velocity: np.ndarray,
    omega: np.ndarray,
    imu: ImuData | None = None,
) -> np.ndarray:
    """Body-frame points at the sweep start (float64, (N, 3)).

    ``velocity`` (m/s) and ``omega`` (rad/s, used without IMU) are the body motion of the previous
    frame in the body frame; ``times`` are seconds from ``stamp``.
    """
    body = points_lidar @ T_imu_lidar[:3, :3].T + T_imu_lidar[:3, 3]
    t = np.clip(np.asarray(times, dtype=np.float64), 0.0, None)
    if t.size == 0 or t.max() <= 0:
        return body
    rots = gyro_rotations(imu, stamp, stamp + float(t.max())) if imu is not None else None
    if rots is not None:
        rotated = rots.apply(stamp + t, body)
    else:
        rotated = np.einsum("nij,nj->ni", rodrigues(t[:, None] * np.asarray(omega, float)), body)
    return rotated + t[:, None] * np.asarray(velocity, float)[None, :]
