"""What a procedural world draws from its seed besides the building: the config values the
user left unset (``sensors``), the motion limits of the platform and the plan of pauses.

Streams: 110 sensors (``draw_sensors``); the limits and the pause plan take the route's
generator (stream 200), in this order.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from paloc.sim.procedural.legs import MotionLimits
from paloc.sim.procedural.sensors import cruise_speed, draw_sensors
from paloc.sim.procedural.timeline import PausePlan

if TYPE_CHECKING:
    from paloc.sim.sim_config import SimConfig

SENSOR_FIELDS = (
    "lidar",
    "platform",
    "seconds",
    "imu_rate",
    "acc_noise_density",
    "gyro_noise_density",
    "acc_bias_rw",
    "gyro_bias_rw",
    "acc_bias_sigma",
    "gyro_bias_sigma",
    "range_noise",
    "dropout",
    "extrinsic_xyz",
    "extrinsic_rpy_deg",
)
PAUSE_PAD = 0.1  # s designed on top of a drawn pause (the spline is exactly still a bit less)


def resolve_config(config: SimConfig) -> tuple[SimConfig, dict]:
    """The config with every value the user left unset drawn from the seed."""
    drawn = draw_sensors(config.seed)
    given = config.model_fields_set
    upd = {k: drawn[k] for k in SENSOR_FIELDS if k not in given}
    lidar = upd.get("lidar", config.lidar)
    if "columns" not in given:
        upd["columns"] = (
            (512 if lidar == "os1-128" else drawn["_columns"]) if lidar.startswith("os1") else None
        )
    if "speed" not in given:
        upd["speed"] = cruise_speed(upd.get("platform", config.platform), drawn["_speed_u"])
    return config.model_copy(update=upd), drawn


def motion_limits(
    platform: str, speed: float, rng: np.random.Generator
) -> tuple[MotionLimits, float]:
    if platform == "handheld":
        lim = MotionLimits(
            speed,
            1.2,
            1.5,
            np.deg2rad(rng.uniform(150, 230)),
            np.deg2rad(245.0),
            np.deg2rad(rng.uniform(120, 230)),
            0.6,
            True,
        )
        return lim, float(rng.uniform(0.5, 3.0))
    lim = MotionLimits(
        speed,
        1.0,
        1.0,
        np.deg2rad(rng.uniform(45, 80)),
        np.deg2rad(90.0),
        np.deg2rad(rng.uniform(45, 90)),
        0.35,
        False,
    )
    return lim, 0.0


def pause_plan(seconds: float, rng: np.random.Generator) -> PausePlan:
    def dur() -> float:
        return float(np.round(rng.uniform(1.0, 8.0), 2))

    in_motion = bool(rng.random() < 0.3)
    start = None if in_motion else dur() + PAUSE_PAD
    preroll = float(rng.uniform(2.5, 5.0)) if in_motion else 0.0
    n_mid = int(min(4, 1 + rng.poisson(seconds / 60.0)))
    kinds = ["corridor"] + [str(rng.choice(["corridor", "room", "any"])) for _ in range(n_mid - 1)]
    times = np.sort(rng.uniform(0.1, 0.8, n_mid)) * seconds
    middle = [(k, dur() + PAUSE_PAD, float(t)) for k, t in zip(kinds, times, strict=True)]
    end = dur() + PAUSE_PAD if rng.random() < 0.7 else None
    return PausePlan(start, preroll, middle, end)
