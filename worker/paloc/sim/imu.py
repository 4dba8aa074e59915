"""IMU samples from the exact trajectory: specific force and angular rate in the body frame.

Each sample is the mean over the sample interval that ends at its stamp, as a real IMU
integrates (or averages its internal, faster samples) between outputs: a point sample would
miss what happens between samples, a foot strike's transient or a vibration above half the
rate. The mean is taken by 3-point Gauss-Legendre quadrature over the interval (the spline's
acceleration is a cubic per knot span, so the force of a level motion is exact).

Noise model (per axis, discrete time with period dt = 1/rate): white noise of standard deviation
``density / sqrt(dt)`` and a bias that starts at ``bias0`` and random-walks with increments of
standard deviation ``bias_rw * sqrt(dt)``. Defaults are the STIM300 values FusionPortable
publishes (acc 1.15e-3 m/s^2/sqrt(Hz), acc bias 3.73e-5 m/s^3/sqrt(Hz), gyro 5.08e-5
rad/s/sqrt(Hz), gyro bias 6.51e-7 rad/s^2/sqrt(Hz)). Gravity is ``gravity`` m/s^2 along -z of
the world; a level IMU at rest reads +gravity on z.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from paloc.sim.trajectory import SplineTrajectory


@dataclass
class ImuNoise:
    acc_noise_density: float = 1.15e-3
    acc_bias_rw: float = 3.73e-5
    gyro_noise_density: float = 5.08e-5
    gyro_bias_rw: float = 6.51e-7
    acc_bias0: tuple[float, float, float] = (0.0, 0.0, 0.0)
    gyro_bias0: tuple[float, float, float] = (0.0, 0.0, 0.0)


@dataclass
class ImuSamples:
    t_ns: np.ndarray  # (M,) int64 ns after the sequence start
    acc: np.ndarray  # (M, 3) measured specific force
    gyr: np.ndarray  # (M, 3) measured angular rate
    acc_true: np.ndarray
    gyr_true: np.ndarray
    acc_bias: np.ndarray  # (M, 3) bias at each sample
    gyr_bias: np.ndarray

    @property
    def t(self) -> np.ndarray:
        return self.t_ns * 1e-9


def simulate_imu(
    traj: SplineTrajectory,
    rate: int,
    seconds: float,
    gravity: float,
    noise: ImuNoise,
    seed: int,
) -> ImuSamples:
    period_ns = 1_000_000_000 // int(rate)
    n = int(round(seconds * rate)) + 1
    t_ns = np.arange(n, dtype=np.int64) * period_ns
    dt = 1.0 / rate
    f, w = interval_mean(traj, t_ns * 1e-9, dt, gravity)
    rng = np.random.default_rng([int(seed), 2])
    white_a = rng.normal(size=(n, 3)) * (noise.acc_noise_density / np.sqrt(dt))
    white_g = rng.normal(size=(n, 3)) * (noise.gyro_noise_density / np.sqrt(dt))
    walk_a = rng.normal(size=(n, 3)) * (noise.acc_bias_rw * np.sqrt(dt))
    walk_g = rng.normal(size=(n, 3)) * (noise.gyro_bias_rw * np.sqrt(dt))
    walk_a[0] = 0.0
    walk_g[0] = 0.0
    ba = np.asarray(noise.acc_bias0, dtype=np.float64) + np.cumsum(walk_a, axis=0)
    bg = np.asarray(noise.gyro_bias0, dtype=np.float64) + np.cumsum(walk_g, axis=0)
    return ImuSamples(
        t_ns=t_ns,
        acc=f + ba + white_a,
        gyr=w + bg + white_g,
        acc_true=f,
        gyr_true=w,
        acc_bias=ba,
        gyr_bias=bg,
    )


def interval_mean(
    traj: SplineTrajectory, t: np.ndarray, dt: float, gravity: float
) -> tuple[np.ndarray, np.ndarray]:
    """Mean specific force and angular rate over (t - dt, t] of each stamp, (N, 3) each."""
    nodes, weights = np.polynomial.legendre.leggauss(3)
    f, w = np.zeros((len(t), 3)), np.zeros((len(t), 3))
    for node, weight in zip(nodes, weights, strict=True):
        f_i, w_i = traj.imu(t - 0.5 * dt * (1.0 - node), gravity)
        f += 0.5 * weight * f_i
        w += 0.5 * weight * w_i
    return f, w
