"""Poses between two LiDAR frames from the IMU, held to both frames' poses.

The run's poses are at the LiDAR rate; a camera or visual-inertial system is scored at 20-200
Hz. Between frames k and k+1 the gyro is integrated from frame k's orientation, and the
specific force, rotated into the world and with gravity added, twice; what the integration
misses at frame k+1 (the gyro bias, the accelerometer bias, the unknown velocity) is spread
over the interval so that the motion ends exactly on frame k+1's pose:

- orientation: R(t) = R_k dR(t_k, t) Exp(s delta_k), s = (t - t_k) / (t_k+1 - t_k), where
  delta_k is the rotation left between the integrated and the estimated R_k+1;
- position: p(t) = p_k + v_k (t - t_k) + q(t), q the double integral of the acceleration from
  rest, v_k the constant velocity that makes p(t_k+1) = p_k+1.

A constant acceleration error b then costs at most b dt^2 / 8 mid-interval (0.06 mm for 0.05
m/s^2 at 10 Hz), a constant gyro bias nothing at first order. The IMU is held constant over
each sample's interval (as a real IMU reports the mean over it); the grid the integration runs
on is the union of the IMU, frame and query stamps, so that every one is an exact grid point.
Everything is vectorised over the whole sequence: the gyro's rotations are chained by a prefix
product (log2 N array compositions), the accelerations by cumulative sums.
"""

from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation

GRAVITY = np.array([0.0, 0.0, -9.81])


def chained(steps: Rotation) -> Rotation:
    """Prefix products: out[j] = steps[0] * ... * steps[j] (Hillis-Steele scan, in order)."""
    out = steps
    shift = 1
    while shift < len(out):
        head = out[:shift]
        tail = out[:-shift] * out[shift:]
        out = Rotation.concatenate([head, tail])
        shift *= 2
    return out


def imu_poses(
    frame_t: np.ndarray,
    frame_R: Rotation,
    frame_p: np.ndarray,
    imu_t: np.ndarray,
    imu_acc: np.ndarray,
    imu_gyr: np.ndarray,
    query_t: np.ndarray,
    gravity: np.ndarray = GRAVITY,
) -> tuple[Rotation, np.ndarray]:
    """Orientations and positions at ``query_t`` (all inside [frame_t[0], frame_t[-1]]).

    ``frame_t`` strictly increasing (>= 2 frames), ``imu_t`` increasing with at least one
    sample at or before each interval's start (earlier intervals hold the first sample).
    """
    grid = np.unique(
        np.concatenate([frame_t, query_t, imu_t[(imu_t > frame_t[0]) & (imu_t < frame_t[-1])]])
    )
    dt = np.diff(grid)
    held = np.clip(np.searchsorted(imu_t, grid[:-1], side="right") - 1, 0, len(imu_t) - 1)
    omega, force = imu_gyr[held], imu_acc[held]

    # the gyro alone, chained from the sequence start: Q[j] is the rotation from grid 0 to j
    steps = Rotation.from_rotvec(omega * dt[:, None])
    Q = Rotation.concatenate([Rotation.identity(), chained(steps)])

    n = len(frame_t)
    interval = np.clip(np.searchsorted(frame_t, grid, side="right") - 1, 0, n - 2)
    start = np.searchsorted(grid, frame_t)  # grid index of each frame's stamp
    span = np.diff(frame_t)

    # the rotation the gyro misses over each interval, spread linearly in time
    integrated_end = frame_R[:-1] * Q[start[:-1]].inv() * Q[start[1:]]
    delta = (integrated_end.inv() * frame_R[1:]).as_rotvec()
    s = (grid - frame_t[interval]) / span[interval]
    R = (
        frame_R[interval]
        * Q[start[interval]].inv()
        * Q
        * Rotation.from_rotvec(s[:, None] * delta[interval])
    )

    # world acceleration on each sub-interval (the rotation at its middle), integrated from rest
    # at each interval's start
    mid = R[:-1] * Rotation.from_rotvec(0.5 * omega * dt[:, None])
    acc = mid.apply(force) + gravity
    sub = interval[:-1]
    V = np.concatenate([[np.zeros(3)], np.cumsum(acc * dt[:, None], axis=0)])
    v_rel = V[:-1] - V[start[sub]]  # velocity at each sub-interval's start, from rest
    P = np.concatenate(
        [[np.zeros(3)], np.cumsum(v_rel * dt[:, None] + 0.5 * acc * dt[:, None] ** 2, axis=0)]
    )
    q = P - P[start[interval]]
    q_end = P[start[1:]] - P[start[:-1]]
    velocity = (frame_p[1:] - frame_p[:-1] - q_end) / span[:, None]
    p = frame_p[interval] + velocity[interval] * (grid - frame_t[interval])[:, None] + q

    at = np.searchsorted(grid, query_t)
    return R[at], p[at]
