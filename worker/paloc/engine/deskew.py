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

from paloc.core.arrays import FloatArray, IntArray
from paloc.core.geometry import pose_matrix, rodrigues
from paloc.io.types import ImuData


class GyroRotations:
    """R(t) (body at t0 -> body at t) on [t0, t1] from piecewise-constant gyro samples.

    Integrated once per sweep at the IMU sample times; any instant inside a sample interval is
    then exact: R(t) = R(t_j) Exp(w_j (t - t_j)). All vectorised, no per-point Python.
    """

    def __init__(self, ts: FloatArray, omegas: FloatArray):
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

    def _split(self, t: FloatArray) -> tuple[IntArray, FloatArray]:
        """Interval index of each instant and the time since that interval's start."""
        t = np.clip(np.atleast_1d(np.asarray(t, dtype=np.float64)), self.ts[0], self.ts[-1])
        j = np.clip(np.searchsorted(self.ts, t, side="right") - 1, 0, len(self.ts) - 2)
        return j, t - self.ts[j]

    def at(self, t: FloatArray) -> FloatArray:
        j, tau = self._split(t)
        R: FloatArray = self.Rs[j] @ rodrigues(self.omegas[j] * tau[:, None])
        return R

    def coefficients(self) -> FloatArray:
        """Per interval j, R(t) = L0 + tau L1 + tau^2 L2 to second order in the angle within it
        (a few mrad: error < 1e-8 rad): R_j Exp(w tau) = (I + tau [a] + tau^2/2 [a]^2) R_j with
        a = R_j w_j. (M-1, 3, 3, 3), k = 0..2 on axis 1."""
        K = np.zeros((len(self.rates), 3, 3))
        a = self.rates
        K[:, 0, 1], K[:, 0, 2], K[:, 1, 2] = -a[:, 2], a[:, 1], -a[:, 0]
        K[:, 1, 0], K[:, 2, 0], K[:, 2, 1] = a[:, 2], -a[:, 1], a[:, 0]
        KR = K @ self.Rs[:-1]
        return np.stack([self.Rs[:-1], KR, 0.5 * (K @ KR)], axis=1)

    def apply(self, t: FloatArray, points: FloatArray) -> FloatArray:
        """R(t_i) p_i for many points."""
        lin = self.coefficients()
        return per_interval(points, t, self.ts, lin, np.zeros(lin.shape[:3]))


def per_interval(
    points: FloatArray, t: FloatArray, ts: FloatArray, lin: FloatArray, off: FloatArray
) -> FloatArray:
    """sum_k tau^k (lin[j, k] p + off[j, k]) for each point p at time t, with j its interval of
    ``ts`` and tau the time since the interval's start (t clipped to [ts[0], ts[-1]]).

    Points are taken a block per interval (sorted by time, as a sweep's points come): one
    (9, 4) x (4, n) product per IMU sample interval, then the polynomial over all points at
    once, instead of gathering a 3x3 matrix per point (a 29 k-point sweep: 1 ms instead of 4.7).
    """
    t = np.clip(np.asarray(t, dtype=np.float64), ts[0], ts[-1])
    pts = np.asarray(points, dtype=np.float64)
    order = None
    if len(t) > 1 and np.any(t[1:] < t[:-1]):
        order = np.argsort(t, kind="stable")
        t, pts = t[order], pts[order]
    m = len(ts) - 1
    cuts = np.r_[0, np.searchsorted(t, ts[1:m], side="left"), len(t)]
    # per interval, (9, 4): rows (term k, axis i), columns x, y, z, 1; points as columns
    A = np.concatenate([lin.reshape(m, 9, 3), off.reshape(m, 9, 1)], 2)
    columns = np.empty((4, len(pts)))
    columns[:3], columns[3] = pts.T, 1.0
    y = np.empty((9, len(pts)))
    for j in np.flatnonzero(cuts[1:] > cuts[:-1]):
        np.matmul(A[j], columns[:, cuts[j] : cuts[j + 1]], out=y[:, cuts[j] : cuts[j + 1]])
    tau = t - np.repeat(ts[:-1], np.diff(cuts))
    out = np.empty_like(pts)
    for i in range(3):  # Horner, a row at a time (a (3, N) -> (N, 3) transpose costs 0.5 ms)
        row = y[6 + i] * tau
        row += y[3 + i]
        row *= tau
        row += y[i]
        out[:, i] = row
    if order is not None:
        out[order] = out.copy()
    return out


def gyro_rotations(imu: ImuData, t0: float, t1: float) -> GyroRotations | None:
    """Gyro integration over [t0, t1]; None when the IMU does not cover the interval."""
    intervals = sample_intervals(imu, t0, t1)
    if intervals is None:
        return None
    ts, idx = intervals
    return GyroRotations(ts, imu.gyr[idx])


def sample_intervals(
    imu: ImuData | None, t0: float, t1: float, slack: float = 0.02
) -> tuple[FloatArray, IntArray] | None:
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


def rotation_between(imu: ImuData, t0: float, t1: float) -> FloatArray | None:
    """R(body t0 -> body t1) from the gyro, 3x3, or None without IMU coverage."""
    rots = gyro_rotations(imu, t0, t1)
    return None if rots is None else rots.Rs[-1]


def sweep_motion(
    stamp: float, t: float, velocity: FloatArray, omega: FloatArray, imu: ImuData | None
) -> FloatArray:
    """4x4 body motion from the sweep start to ``stamp + t`` (same model as ``deskew``)."""
    R = rotation_between(imu, stamp, stamp + t) if imu is not None and t > 0 else None
    if R is None:
        R = rodrigues(t * np.asarray(omega, float))[0]
    return pose_matrix(R, t * np.asarray(velocity, float))


def deskew(
    points_lidar: FloatArray,
    times: FloatArray,
    stamp: float,
    T_imu_lidar: FloatArray,
    velocity: FloatArray,
    omega: FloatArray,
    imu: ImuData | None = None,
) -> FloatArray:
    """Body-frame points at the sweep start (float64, (N, 3)).

    ``velocity`` (m/s) and ``omega`` (rad/s, used without IMU) are the body motion of the previous
    frame in the body frame; ``times`` are seconds from ``stamp``.
    """
    body = points_lidar @ T_imu_lidar[:3, :3].T + T_imu_lidar[:3, 3]
    t = np.clip(np.asarray(times, dtype=np.float64), 0.0, None)
    if t.size == 0 or t.max() <= 0:
        unmoved: FloatArray = body
        return unmoved
    rots = gyro_rotations(imu, stamp, stamp + float(t.max())) if imu is not None else None
    if rots is not None:
        rotated = rots.apply(stamp + t, body)
    else:
        rotated = np.einsum("nij,nj->ni", rodrigues(t[:, None] * np.asarray(omega, float)), body)
    moved: FloatArray = rotated + t[:, None] * np.asarray(velocity, float)[None, :]
    return moved
