"""Sensor, platform and noise parameters drawn per seed (each one overridable in ``SimConfig``).

Drawn in a fixed order from their own stream, so overriding one value (``--lidar``) leaves the
others, and the world, as they were:

- LiDAR: every simulated model with equal probability; Ouster OS1 at 512 or 1024 columns
  (the OS1-128 at 512) to keep bag sizes sane.
- platform: handheld or quadruped; cruise speed 0.8-1.6 m/s (handheld) or 0.4-1.0 m/s.
- sequence length 60-180 s; IMU rate one of 200, 250, 320, 400 Hz.
- IMU grade g, log-uniform in [1, 5]: noise densities g x the STIM300 values, bias random walks
  g^1.5 x, initial bias sigmas g x (tactical grade at g = 1, a consumer MEMS at g ~ 5).
- LiDAR range noise 1-3 cm, dropout 0-3 %; the mount: translation within +-8 cm (z 2-15 cm
  above the IMU), rotation within +-3 degrees per axis.
"""

from __future__ import annotations

import numpy as np

LIDARS = ("os1-128", "os1-64", "os1-32", "vlp16", "hdl32", "hesai")
PLATFORM_SPEEDS = {"handheld": (0.8, 1.6), "quadruped": (0.4, 1.0)}
SECONDS = (60.0, 180.0)
IMU_RATES = (200, 250, 320, 400)
STIM300 = {
    "acc_noise_density": 1.15e-3,
    "gyro_noise_density": 5.08e-5,
    "acc_bias_rw": 3.73e-5,
    "gyro_bias_rw": 6.51e-7,
    "acc_bias_sigma": 0.01,
    "gyro_bias_sigma": 2e-4,
}
GRADE = (1.0, 5.0)


def draw_sensors(seed: int) -> dict:
    """The drawn values (SimConfig field names) and the draws behind them (``_grade`` etc.)."""
    rng = np.random.default_rng([int(seed), 110])
    lidar = str(LIDARS[int(rng.integers(len(LIDARS)))])
    cols = int(rng.choice([512, 1024]))
    columns = (512 if lidar == "os1-128" else cols) if lidar.startswith("os1") else None
    platform = "handheld" if rng.random() < 0.5 else "quadruped"
    speed_u = float(rng.random())
    seconds = float(np.round(rng.uniform(*SECONDS), 1))
    imu_rate = int(IMU_RATES[int(rng.integers(len(IMU_RATES)))])
    g = float(np.exp(rng.uniform(np.log(GRADE[0]), np.log(GRADE[1]))))
    imu = {
        "acc_noise_density": STIM300["acc_noise_density"] * g,
        "gyro_noise_density": STIM300["gyro_noise_density"] * g,
        "acc_bias_rw": STIM300["acc_bias_rw"] * g**1.5,
        "gyro_bias_rw": STIM300["gyro_bias_rw"] * g**1.5,
        "acc_bias_sigma": STIM300["acc_bias_sigma"] * g,
        "gyro_bias_sigma": STIM300["gyro_bias_sigma"] * g,
    }
    range_noise = float(np.round(rng.uniform(0.01, 0.03), 4))
    dropout = float(np.round(rng.uniform(0.0, 0.03), 4))
    xyz = rng.uniform(-0.08, 0.08, 3)
    xyz[2] = rng.uniform(0.02, 0.15)
    rpy = rng.uniform(-3.0, 3.0, 3)
    return {
        "lidar": lidar,
        "columns": columns,
        "platform": platform,
        "seconds": seconds,
        "imu_rate": imu_rate,
        **{k: float(f"{v:.6g}") for k, v in imu.items()},
        "range_noise": range_noise,
        "dropout": dropout,
        "extrinsic_xyz": tuple(float(np.round(v, 4)) for v in xyz),
        "extrinsic_rpy_deg": tuple(float(np.round(v, 3)) for v in rpy),
        "_grade": float(np.round(g, 4)),
        "_columns": cols,
        "_speed_u": speed_u,
    }


def cruise_speed(platform: str, u: float) -> float:
    lo, hi = PLATFORM_SPEEDS[platform]
    return float(np.round(lo + u * (hi - lo), 3))
