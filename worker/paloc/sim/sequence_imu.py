"""The IMU of a sequence: initial biases drawn from the seed, samples at absolute stamps.

The biases come from their own stream (``[seed, 4]``) so that changing anything else about a
sequence leaves them as they were; ``metadata.json`` reports them as drawn.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from paloc.sim.imu import ImuNoise, ImuSamples, simulate_imu

if TYPE_CHECKING:
    from paloc.sim.sim_config import SimConfig
    from paloc.sim.trajectory import SplineTrajectory


@dataclass
class SequenceImu:
    samples: ImuSamples  # times relative to the sequence start
    abs_ns: np.ndarray  # absolute stamps of the samples
    acc_bias0: np.ndarray  # drawn initial biases
    gyro_bias0: np.ndarray


def sequence_imu(config: SimConfig, traj: SplineTrajectory, noise: dict) -> SequenceImu:
    """Simulate the IMU along ``traj`` with the effective ``noise`` of ``config``."""
    rng = np.random.default_rng([config.seed, 4])
    ba0 = rng.normal(0.0, 1.0, 3) * noise["acc_bias_sigma"]
    bg0 = rng.normal(0.0, 1.0, 3) * noise["gyro_bias_sigma"]
    imu = simulate_imu(
        traj,
        config.imu_rate,
        config.seconds,
        config.gravity,
        ImuNoise(
            noise["acc_noise_density"],
            noise["acc_bias_rw"],
            noise["gyro_noise_density"],
            noise["gyro_bias_rw"],
            tuple(ba0),
            tuple(bg0),
        ),
        config.seed,
    )
    return SequenceImu(imu, imu.t_ns + config.start_ns, ba0, bg0)
