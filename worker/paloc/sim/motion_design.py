"""The designed motion of a fixed scene: a speed profile with stops, the path, the gait.

A sequence stands still at the start and in the middle (for the engine's stationary
detection and the IMU's initial biases), walks the loop in two legs at a cruise speed with
smooth ramps, and carries the platform's gait on top. ``design_motion`` fixes the plan from
the seed and returns the deterministic pose function that ``SplineTrajectory`` samples.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from paloc.sim.gait import Platform, draw_gait, gait_pose
from paloc.sim.walk_path import Path


@dataclass
class MotionPlan:
    seconds: float
    stationary: float  # designed length of each stationary period (start, middle)
    speed: float
    path_start: float  # arc length at t = 0
    params: dict = field(default_factory=dict)


def _smoothstep(u: np.ndarray) -> np.ndarray:
    u = np.clip(u, 0.0, 1.0)
    return u * u * u * (10.0 + u * (-15.0 + 6.0 * u))


def speed_profile(t: np.ndarray, seconds: float, still: float, ramp: float) -> np.ndarray:
    """Normalised speed (0..1): still, leg 1, still, leg 2 (ends at rest at ``seconds``)."""
    leg = (seconds - 2 * still) / 2
    r = min(ramp, leg / 2)
    w = np.zeros_like(t)
    for a in (still, 2 * still + leg):
        b = a + leg
        up = _smoothstep((t - a) / r)
        down = _smoothstep((b - t) / r)
        inside = (t > a) & (t < b)
        w = np.where(inside, np.minimum(up, down), w)
    return w


def design_motion(
    path: Path,
    platform: Platform,
    seconds: float,
    stationary: float,
    rng: np.random.Generator,
    speed: float | None = None,
    path_start: float | None = None,
    dt: float = 0.001,
) -> tuple[Callable[[np.ndarray], np.ndarray], MotionPlan]:
    """A function t -> (N, 6) designed pose (x, y, z, yaw, pitch, roll) and its plan.

    The plan is fixed from ``rng`` here; the returned function is deterministic.
    """
    v = float(speed) if speed is not None else float(rng.uniform(*platform.speed_range))
    grid = np.arange(-1.0, seconds + 1.0 + dt / 2, dt)
    w = speed_profile(grid, seconds, stationary, platform.ramp_time)
    dist = np.concatenate([[0.0], np.cumsum(0.5 * (w[1:] + w[:-1]) * v * dt)])
    dist -= dist[np.searchsorted(grid, 0.0)]
    mid = stationary + (seconds - 2 * stationary) / 2  # end of leg 1 ... start of the mid stop
    leg1 = float(np.interp(mid, grid, dist))
    s0 = path.anchor_s - leg1 if path_start is None else float(path_start)

    gait = draw_gait(rng, platform)
    tilt = gait.tilt
    plan = MotionPlan(
        seconds=seconds,
        stationary=stationary,
        speed=v,
        path_start=s0 % path.length,
        params={
            "gait_frequency_hz": v / platform.stride,
            "base_roll_deg": float(np.rad2deg(tilt[0])),
            "base_pitch_deg": float(np.rad2deg(tilt[1])),
        },
    )

    def pose(t: np.ndarray) -> np.ndarray:
        t = np.asarray(t, dtype=np.float64)
        d = np.interp(t, grid, dist)  # distance walked since t = 0
        env = np.interp(t, grid, w)
        return gait_pose(platform, gait, path.at(s0 + d), d, env)

    return pose, plan
