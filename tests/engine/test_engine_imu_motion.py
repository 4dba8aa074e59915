"""IMU propagation for deskewing: exact for piecewise-constant samples, and the deskew it gives."""

from __future__ import annotations

import numpy as np

from paloc.core.geometry import rodrigues
from paloc.engine.imu_motion import ImuMotion
from paloc.io.types import ImuData

G_WORLD = np.array([0.0, 0.0, -9.81])


def _turning_and_accelerating(rate: float = 0.5, acc=(0.8, -0.3, 0.2), v0=(1.0, 0.2, 0.0)):
    """Body at the world origin at t=0, yawing at ``rate`` while its centre accelerates
    uniformly in the world: p(t) = v0 t + a t^2 / 2, R(t) = Rz(rate t). IMU at 400 Hz."""
    t = np.arange(0.0, 0.3, 1 / 400)
    R = rodrigues(np.outer(t, [0.0, 0.0, rate]))
    specific = np.einsum("nji,j->ni", R, np.asarray(acc) - G_WORLD)  # R^T (a - g)
    imu = ImuData(t, specific, np.tile([0.0, 0.0, rate], (len(t), 1)))

    def truth(tq):
        return rodrigues(np.outer(tq, [0.0, 0.0, rate])), np.outer(tq, v0) + 0.5 * np.outer(
            tq**2, acc
        )

    return imu, truth, np.asarray(v0)


def test_propagation_matches_the_exact_motion():
    imu, truth, v0 = _turning_and_accelerating()
    motion = ImuMotion.propagate(imu, 0.0, 0.25, v0, G_WORLD, np.zeros(3), np.zeros(3))
    tq = np.array([0.0, 0.0123, 0.1, 0.2499])
    R_true, p_true = truth(tq)
    np.testing.assert_allclose(motion.position(tq), p_true, atol=1e-9)
    for k, t in enumerate(tq):
        np.testing.assert_allclose(motion.pose(t)[:3, :3], R_true[k], atol=1e-9)


def test_biases_are_removed():
    imu, truth, v0 = _turning_and_accelerating()
    b_acc, b_gyr = np.array([0.05, -0.02, 0.03]), np.array([1e-3, -2e-3, 5e-4])
    biased = ImuData(imu.t, imu.acc + b_acc, imu.gyr + b_gyr)
    motion = ImuMotion.propagate(biased, 0.0, 0.25, v0, G_WORLD, b_acc, b_gyr)
    np.testing.assert_allclose(
        motion.position(np.array([0.2])), truth(np.array([0.2]))[1], atol=1e-9
    )
    naive = ImuMotion.propagate(biased, 0.0, 0.25, v0, G_WORLD, np.zeros(3), np.zeros(3))
    assert np.linalg.norm(naive.position(np.array([0.2])) - truth(np.array([0.2]))[1]) > 5e-4


def test_deskew_recovers_a_static_scene_from_a_sweep_started_later():
    """State known at t=0, sweep starts at 0.1 s: points of a fixed world are measured along the
    sweep and must come out in the body frame at the sweep start, whatever the motion."""
    imu, truth, v0 = _turning_and_accelerating()
    rng = np.random.default_rng(0)
    world = rng.uniform(-10, 10, (500, 3))
    stamp, times = 0.1, np.sort(rng.uniform(0, 0.1, 500))
    R_t, p_t = truth(stamp + times)
    measured = np.einsum("nji,nj->ni", R_t, world - p_t)  # R(t)^T (x - p(t))
    motion = ImuMotion.propagate(imu, 0.0, 0.2, v0, G_WORLD, np.zeros(3), np.zeros(3))
    R_s, p_s = truth(np.array([stamp]))
    expected = (world - p_s[0]) @ R_s[0]
    np.testing.assert_allclose(motion.deskew(measured, times, stamp), expected, atol=1e-8)
    M = motion.between(stamp, stamp + 0.05)
    R_m, p_m = truth(np.array([stamp + 0.05]))
    np.testing.assert_allclose(M[:3, 3], R_s[0].T @ (p_m[0] - p_s[0]), atol=1e-9)


def test_deskew_does_not_depend_on_the_order_of_the_points():
    """Sweeps come sorted by time, and are taken a block per IMU interval; points out of order
    (a driver that interleaves returns) must give the same points in their own order."""
    imu, truth, v0 = _turning_and_accelerating()
    rng = np.random.default_rng(1)
    stamp, times = 0.1, np.sort(rng.uniform(-0.01, 0.12, 2000))  # outside the sweep: clipped
    points = rng.uniform(-20, 20, (2000, 3))
    motion = ImuMotion.propagate(imu, 0.0, 0.2, v0, G_WORLD, np.zeros(3), np.zeros(3))
    in_order = motion.deskew(points, times, stamp)
    shuffle = rng.permutation(len(points))
    np.testing.assert_array_equal(
        motion.deskew(points[shuffle], times[shuffle], stamp), in_order[shuffle]
    )
    assert motion.deskew(points[:0], times[:0], stamp).shape == (0, 3)


def test_gyro_rotation_of_many_points_matches_the_rotation_at_each_instant():
    from paloc.engine.deskew import gyro_rotations

    imu, truth, _ = _turning_and_accelerating(rate=2.0)
    rots = gyro_rotations(imu, 0.05, 0.17)
    rng = np.random.default_rng(2)
    t = rng.uniform(0.05, 0.17, 300)
    points = rng.uniform(-30, 30, (300, 3))
    expected = np.einsum("nij,nj->ni", truth(t - 0.05)[0], points)  # constant rate
    # to second order in the angle within one 2.5 ms interval: 5 mrad -> 2e-8 rad, 0.6 um at 30 m
    np.testing.assert_allclose(rots.apply(t, points), expected, rtol=0, atol=2e-6)
