"""The checks of a designed motion: the body's clearance from every surface, and the maxima of
speed, acceleration, yaw rate and angular rate (``metadata.world.motion``)."""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from paloc.sim.raycaster import Raycaster
from paloc.sim.scene_types import Scene
from paloc.sim.trajectory import SplineTrajectory

if TYPE_CHECKING:
    from paloc.sim.sim_config import SimConfig

CLEARANCE = 0.3


def check_motion(traj: SplineTrajectory, scene: Scene, cfg: SimConfig) -> dict:
    """Clearance of the body (IMU) from every surface, speed, acceleration and yaw-rate maxima."""
    t = np.arange(0.0, cfg.seconds + 1e-9, 0.005)
    s = traj.spline(t)
    ds = traj._d1(t)
    dds = traj._d2(t)
    speed = np.linalg.norm(ds[:, :3], axis=1)
    acc = np.linalg.norm(dds[:, :3], axis=1)
    acc_h = np.linalg.norm(dds[:, :2], axis=1)
    yaw_rate = np.abs(ds[:, 3])
    _, w = traj.imu(t, cfg.gravity)
    rc = Raycaster(scene, "world")
    d = rc.distance(s[::4, :3], exact=False)
    return {
        "max_speed": round(float(speed.max()), 4),
        "max_acceleration": round(float(acc.max()), 4),
        "max_horizontal_acceleration": round(float(acc_h.max()), 4),
        "max_yaw_rate_deg_s": round(float(np.degrees(yaw_rate.max())), 3),
        "max_angular_rate_deg_s": round(float(np.degrees(np.linalg.norm(w, axis=1).max())), 3),
        "min_clearance_m": round(float(d.min()), 4),
        "clearance_ok": bool(d.min() >= CLEARANCE),
    }
