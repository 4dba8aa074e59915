"""The legs of a route as the walker moves along them: the speed factor ``m(s)`` <= 1 set by
the curvature (lateral acceleration, yaw rate), by stairs and ramps, then eroded and smoothed;
the heading of a handheld rig that turns into corners ahead of the path; and the
pseudo-arc-length sigma = int ds / m(s) that the moves run in (``motion``).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.ndimage import gaussian_filter1d, minimum_filter1d

from paloc.sim.procedural.path import OpenPath


def smoothstep(u: np.ndarray) -> np.ndarray:
    u = np.clip(u, 0.0, 1.0)
    return u * u * u * (10.0 + u * (-15.0 + 6.0 * u))


@dataclass
class MotionLimits:
    speed: float  # cruise speed, m/s
    ramp_time: float  # s from rest to cruise
    lateral_acc: float  # m/s^2 in turns
    turn_rate: float  # rad/s: the rig's yaw rate aimed for in turns
    max_yaw_rate: float  # rad/s: never exceeded by turns
    spin_rate: float  # rad/s: peak rate turning on the spot
    stairs_speed: float  # m/s on stairs
    sharpen: bool  # the rig turns into corners faster than the path (handheld)


@dataclass
class Leg:
    path: OpenPath
    m: np.ndarray
    sigma: np.ndarray
    yaw_heading: np.ndarray


def _sharpen(path: OpenPath, m: np.ndarray, lim: MotionLimits) -> np.ndarray:
    """Heading of the rig: each turn's heading change compressed to a shorter stretch, so the
    yaw rate at the turn reaches ``lim.turn_rate`` (a handheld rig looks into corners)."""
    h = path.heading.copy()
    k = np.abs(path.curvature) > 0.05
    if not k.any():
        return h
    idx = np.flatnonzero(k)
    groups = np.split(idx, np.flatnonzero(np.diff(idx) > int(0.3 / path.DS)) + 1)
    pad = int(0.3 / path.DS)
    for g in groups:
        i0, i1 = max(0, g[0] - pad), min(len(h) - 1, g[-1] + pad)
        if i0 == 0 or i1 == len(h) - 1:
            continue  # keep the ends (turns on the spot join there)
        delta = h[i1] - h[i0]
        span = path.s[i1] - path.s[i0]
        v_turn = lim.speed * float(m[i0 : i1 + 1].min())
        ln = float(np.clip(1.875 * abs(delta) * v_turn / lim.turn_rate, 0.15 * span, span))
        c = 0.5 * (path.s[i0] + path.s[i1])
        u = (path.s[i0 : i1 + 1] - (c - ln / 2)) / ln
        h[i0 : i1 + 1] = h[i0] + delta * smoothstep(u)
    return h


def _speed_factor(path: OpenPath, lim: MotionLimits, yaw_heading: np.ndarray | None) -> np.ndarray:
    v = lim.speed
    kappa = np.abs(path.curvature)
    with np.errstate(divide="ignore"):
        m = np.minimum(1.0, np.sqrt(lim.lateral_acc / np.maximum(kappa, 1e-9)) / v)
        m = np.minimum(m, lim.turn_rate / np.maximum(kappa, 1e-9) / v)
        if yaw_heading is not None:
            dh = np.abs(np.gradient(yaw_heading) / path.DS)
            m = np.minimum(m, 0.97 * lim.max_yaw_rate / np.maximum(dh, 1e-9) / v)
    slope = np.abs(path.slope)
    m = np.where(slope > 0.3, np.minimum(m, lim.stairs_speed / v), m)
    m = np.where((slope > 0.03) & (slope <= 0.3), np.minimum(m, 0.85), m)
    n = int(0.8 / path.DS)
    m = minimum_filter1d(m, 2 * n + 1, mode="nearest")
    m = gaussian_filter1d(m, 0.25 / path.DS, mode="nearest")
    return np.clip(m, 0.12, 1.0)


def make_legs(paths: list[OpenPath], lim: MotionLimits) -> list[Leg]:
    legs = []
    for p in paths:
        m0 = _speed_factor(p, lim, None)
        yh = _sharpen(p, m0, lim) if lim.sharpen else p.heading
        m = _speed_factor(p, lim, yh)
        sigma = np.concatenate([[0.0], np.cumsum(0.5 * (1 / m[1:] + 1 / m[:-1]) * np.diff(p.s))])
        legs.append(Leg(p, m, sigma, yh))
    return legs
