"""Smooth 6-DoF body (IMU) trajectories for a handheld rig or a quadruped walking a scene path.

The motion is *designed* from a walking path (a closed loop of waypoints, rounded and smoothed),
a speed profile with stationary periods and gait oscillations (bobbing, sway, roll/pitch shake),
and is then represented exactly by a degree-5 B-spline in (x, y, z, yaw, pitch, roll) whose
control points are the designed motion sampled on a uniform knot grid (Schoenberg's variation
diminishing approximation). The B-spline *is* the ground truth: position, velocity and
acceleration, the Euler angles and their rates are its analytic derivatives, so the simulated IMU
is exactly consistent with the poses. Where the designed motion stands still, the control points
are identical and the spline is exactly constant (``stationary_intervals``).

Rotation convention: R_world_body = Rz(yaw) @ Ry(pitch) @ Rx(roll) (scipy ``"ZYX"``).
Time is relative to the sequence start (seconds); the world frame has z up.

The path is in ``walk_path``, the platforms and their gait in ``gait``, the designed motion of
a fixed scene in ``motion_design``; this module is the exact trajectory made of them.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
from scipy.interpolate import BSpline

from paloc.core.geometry import euler_to_matrix

DEGREE = 5


def body_rates(ang: np.ndarray, dang: np.ndarray) -> np.ndarray:
    """Body-frame angular velocity from ZYX Euler angles and their time derivatives."""
    _, p, r = ang[..., 0], ang[..., 1], ang[..., 2]
    dy, dp, dr = dang[..., 0], dang[..., 1], dang[..., 2]
    wx = dr - dy * np.sin(p)
    wy = dp * np.cos(r) + dy * np.sin(r) * np.cos(p)
    wz = -dp * np.sin(r) + dy * np.cos(r) * np.cos(p)
    return np.stack([wx, wy, wz], axis=-1)


class SplineTrajectory:
    """Degree-5 uniform B-spline in (x, y, z, yaw, pitch, roll); exact derivatives."""

    def __init__(
        self,
        pose_fn: Callable[[np.ndarray], np.ndarray],
        t0: float,
        t1: float,
        knot_dt: float = 0.01,
    ):
        k = DEGREE
        h = float(knot_dt)
        pad = (k + 2) * h
        n_int = int(np.ceil((t1 - t0 + 2 * pad) / h))
        start = t0 - pad
        knots = start + h * np.arange(n_int + 2 * k + 1)
        n_ctrl = len(knots) - k - 1
        greville = np.array([knots[i + 1 : i + k + 1].mean() for i in range(n_ctrl)])
        ctrl = pose_fn(greville)
        self.knot_dt = h
        self.t0, self.t1 = t0, t1
        self.knots, self.ctrl, self.greville = knots, ctrl, greville
        self.spline = BSpline(knots, ctrl, k, extrapolate=False)
        self._d1 = self.spline.derivative(1)
        self._d2 = self.spline.derivative(2)

    # -- evaluation ----------------------------------------------------------------------------
    def state(self, t: np.ndarray) -> np.ndarray:
        return self.spline(np.asarray(t, dtype=np.float64))

    def pose(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(R_world_body (N, 3, 3), p_world_body (N, 3))."""
        s = self.state(t)
        return euler_to_matrix(s[..., 3:]), s[..., :3]

    def velocity(self, t: np.ndarray) -> np.ndarray:
        return self._d1(np.asarray(t, dtype=np.float64))[..., :3]

    def imu(self, t: np.ndarray, gravity: float) -> tuple[np.ndarray, np.ndarray]:
        """True specific force and angular velocity in the body frame, (N, 3) each."""
        t = np.asarray(t, dtype=np.float64)
        s, ds, dds = self.spline(t), self._d1(t), self._d2(t)
        R = euler_to_matrix(s[..., 3:])
        acc_w = dds[..., :3].copy()
        acc_w[..., 2] += gravity  # a - g with g = (0, 0, -gravity)
        f_b = np.einsum("...ji,...j->...i", R, acc_w)
        w_b = body_rates(s[..., 3:], ds[..., 3:])
        return f_b, w_b

    def stationary_intervals(self, tol: float = 0.0, min_length: float = 1.0) -> list[tuple]:
        """Intervals [a, b] (relative s) where the spline is exactly constant (all 6 channels)."""
        k = DEGREE
        same = np.all(np.abs(np.diff(self.ctrl, axis=0)) <= tol, axis=1)  # c_i == c_{i+1}
        out = []
        # knot span j (t_j .. t_{j+1}), j in [k, n_ctrl-1], depends on c_{j-k} .. c_j
        n_ctrl = len(self.ctrl)
        run = np.zeros(n_ctrl, dtype=bool)  # run[j]: c_{j-k} .. c_j all equal
        for j in range(k, n_ctrl):
            run[j] = bool(np.all(same[j - k : j]))
        j = k
        while j < n_ctrl:
            if run[j]:
                j0 = j
                while j + 1 < n_ctrl and run[j + 1]:
                    j += 1
                a = max(self.knots[j0], self.t0)
                b = min(self.knots[j + 1], self.t1)
                if b - a >= min_length:
                    out.append((float(a), float(b)))
            j += 1
        return out
