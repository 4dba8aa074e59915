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
from scipy.spatial.transform import Rotation, Slerp

from paloc.io.types import ImuData


def gyro_rotations(imu: ImuData, t0: float, t1: float) -> tuple[np.ndarray, Rotation] | None:
    """Rotations R(t) (body at t0 -> body at t) at the IMU stamps covering [t0, t1].

    Piecewise-constant gyro between samples; None when the IMU does not cover the interval.
    """
    if len(imu) < 2 or imu.t[0] > t0 + 0.02 or imu.t[-1] < t1 - 0.02:
        return None
    i0 = max(int(np.searchsorted(imu.t, t0, side="right")) - 1, 0)
    i1 = min(int(np.searchsorted(imu.t, t1, side="left")) + 1, len(imu))
    ts = np.clip(imu.t[i0:i1], t0, t1)
    ts[0], ts[-1] = t0, max(t1, ts[-1])
    dt = np.diff(ts)
    steps = Rotation.from_rotvec(imu.gyr[i0 : i1 - 1] * dt[:, None])
    quats = [Rotation.identity()]
    for step in steps:  # a few dozen samples per frame; composition order matters
        quats.append(quats[-1] * step)
    return ts, Rotation.concatenate(quats)


def rotation_between(imu: ImuData, t0: float, t1: float) -> np.ndarray | None:
    """R(body t0 -> body t1) from the gyro, 3x3, or None without IMU coverage."""
    rots = gyro_rotations(imu, t0, t1)
    if rots is None:
        return None
    ts, R = rots
    return Slerp(ts, R)([min(t1, ts[-1])]).as_matrix()[0] if ts[-1] > ts[0] else np.eye(3)


def sweep_motion(
    stamp: float, t: float, velocity: np.ndarray, omega: np.ndarray, imu: ImuData | None
) -> np.ndarray:
    """4x4 body motion from the sweep start to ``stamp + t`` (same model as ``deskew``)."""
    R = rotation_between(imu, stamp, stamp + t) if imu is not None and t > 0 else None
    if R is None:
        R = Rotation.from_rotvec(t * np.asarray(omega, float)).as_matrix()
    M = np.eye(4)
    M[:3, :3] = R
    M[:3, 3] = t * np.asarray(velocity, float)
    return M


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
        ts, R = rots
        if ts[-1] > ts[0]:
            Rt = Slerp(ts, R)(np.clip(stamp + t, ts[0], ts[-1]))
        else:
            Rt = Rotation.identity(len(t))
    else:
        Rt = Rotation.from_rotvec(t[:, None] * np.asarray(omega, float)[None, :])
    return Rt.apply(body) + t[:, None] * np.asarray(velocity, float)[None, :]
