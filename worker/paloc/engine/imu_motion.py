"""Body motion over a short interval from the IMU, started from the graph's state.

Deskewing with a constant velocity taken at the previous sweep start ignores what happens in
between: a handheld sensor bounces with the gait (vertical accelerations of ~3 m/s^2 at 1.7 Hz),
so that velocity is up to 0.3 m/s off by the next sweep, and a sweep deskewed with it is bent by
up to 1.5 cm. The map factor reads that bend as roll and pitch (1 mrad on the simulated
corridor); the IMU factor then explains the leaked gravity with a drifting accelerometer bias,
and where the map cannot observe the position (the corridor axis) the trajectory walks away.

Here the state of the last optimised frame (body velocity, gravity in the body frame, biases)
is propagated through every IMU sample up to the end of the next sweep: position, velocity and
rotation relative to that frame's body axes, exact for piecewise-constant samples up to the
rotation inside one 2.5 ms sample interval. All per-point work is vectorised.
"""

from __future__ import annotations

import numpy as np

from paloc.core.arrays import FloatArray, IntArray
from paloc.core.geometry import pose_matrix
from paloc.engine.deskew import GyroRotations, per_interval, sample_intervals
from paloc.io.types import ImuData


class ImuMotion:
    """Rotation R(t), position p(t) of the body at t in the body frame at ``t0``."""

    def __init__(
        self,
        ts: FloatArray,
        gyr: FloatArray,
        acc: FloatArray,
        velocity_body: FloatArray,
        gravity_body: FloatArray,
    ):
        """``ts``: interval boundaries; ``gyr``, ``acc``: bias-corrected samples held over each."""
        self.rots = GyroRotations(ts, gyr)
        dts = np.diff(ts)[:, None]
        # acceleration in the t0 body frame, held over each sample interval
        self.alpha = np.einsum("nij,nj->ni", self.rots.Rs[:-1], acc) + gravity_body
        self.v = np.asarray(velocity_body, float) + np.vstack(
            [np.zeros(3), np.cumsum(self.alpha * dts, 0)]
        )
        dp = self.v[:-1] * dts + 0.5 * self.alpha * dts**2
        self.p = np.vstack([np.zeros(3), np.cumsum(dp, 0)])

    @classmethod
    def propagate(
        cls,
        imu: ImuData | None,
        t0: float,
        t1: float,
        velocity_body: FloatArray,
        gravity_body: FloatArray,
        acc_bias: FloatArray,
        gyr_bias: FloatArray,
    ) -> ImuMotion | None:
        """The motion over [t0, t1] from the state at t0; None when the IMU does not cover it."""
        intervals = sample_intervals(imu, t0, t1)
        if intervals is None:
            return None
        ts, idx = intervals
        assert imu is not None  # the intervals are the IMU's
        return cls(
            ts,
            imu.gyr[idx] - np.asarray(gyr_bias, float),
            imu.acc[idx] - np.asarray(acc_bias, float),
            velocity_body,
            gravity_body,
        )

    def position(
        self, t: FloatArray, split: tuple[IntArray, FloatArray] | None = None
    ) -> FloatArray:
        j, tau = self.rots._split(t) if split is None else split
        tau = tau[:, None]
        p: FloatArray = self.p[j] + self.v[j] * tau + 0.5 * self.alpha[j] * tau**2
        return p

    def pose(self, t: float) -> FloatArray:
        """4x4 body pose at t in the t0 body frame."""
        return pose_matrix(self.rots.at(np.array([t]))[0], self.position(np.array([t]))[0])

    def between(self, ta: float, tb: float) -> FloatArray:
        """4x4 motion of the body from ta to tb (expressed in the body frame at ta)."""
        motion: FloatArray = np.linalg.inv(self.pose(ta)) @ self.pose(tb)
        return motion

    def deskew(self, points_body: FloatArray, times: FloatArray, stamp: float) -> FloatArray:
        """Body-frame points measured at ``stamp + times`` moved to the body frame at ``stamp``:
        R_s^T (R(t) p + p(t) - p_s), a polynomial in the time into each IMU sample interval."""
        t = stamp + np.clip(np.asarray(times, dtype=np.float64), 0.0, None)
        T_s = self.pose(stamp)
        R_sT = T_s[:3, :3].T
        lin = R_sT @ self.rots.coefficients()
        off = np.stack([self.p[:-1] - T_s[:3, 3], self.v[:-1], 0.5 * self.alpha], axis=1) @ R_sT.T
        return per_interval(points_body, t, self.rots.ts, lin, off)
