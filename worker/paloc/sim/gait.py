"""How a handheld rig and a quadruped move along a path: the platforms and their gait.

A platform is a height, a speed range and the amplitudes of its oscillations (bobbing, sway,
roll/pitch/yaw shake, slow wander, a fixed tilt); ``draw_gait`` draws the random part of a
gait from the sequence's seed and ``gait_pose`` adds it to a path point. The fixed scenes and
the procedural worlds share both.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np


@dataclass(frozen=True)
class Platform:
    name: str
    speed_range: tuple[float, float]  # m/s, cruise speed drawn from it
    height: float  # IMU above the floor, m
    stride: float  # m travelled per oscillation cycle (sets the gait frequency)
    ramp_time: float  # s to accelerate to cruise speed
    bob: float  # vertical oscillation amplitude at the gait frequency, m
    bob2: float  # ... at twice the gait frequency, m
    sway: float  # lateral amplitude, m (handheld: half the step frequency)
    sway_ratio: float  # sway frequency / gait frequency
    roll_deg: float
    pitch_deg: float
    yaw_deg: float
    follow_slope: float  # 1: body pitch follows the floor slope (legged), 0: stays level
    base_tilt_deg: float  # constant roll/pitch of the rig, drawn in +-this
    wander: float  # amplitude of slow random lateral/vertical wandering, m


PLATFORMS: dict[str, Platform] = {
    "handheld": Platform(
        name="handheld",
        speed_range=(1.0, 1.5),
        height=1.35,
        stride=0.65,  # one step: ~1.8 Hz at 1.2 m/s
        ramp_time=1.2,
        bob=0.02,
        bob2=0.004,
        sway=0.025,
        sway_ratio=0.5,
        roll_deg=2.0,
        pitch_deg=1.5,
        yaw_deg=1.5,
        follow_slope=0.3,
        base_tilt_deg=3.0,
        wander=0.03,
    ),
    "quadruped": Platform(
        name="quadruped",
        speed_range=(0.5, 1.0),
        height=0.55,
        stride=0.25,  # gait cycle: 2..4 Hz over 0.5..1 m/s
        ramp_time=1.0,
        bob=0.006,
        bob2=0.003,
        sway=0.004,
        sway_ratio=1.0,
        roll_deg=1.2,
        pitch_deg=0.8,
        yaw_deg=0.5,
        follow_slope=1.0,
        base_tilt_deg=1.0,
        wander=0.01,
    ),
}


@dataclass(frozen=True)
class GaitDraw:
    """The random part of a platform's gait: phases, fixed tilt, slow wander sinusoids."""

    phase0: np.ndarray  # (6,) rad
    tilt: np.ndarray  # (2,) rad: roll, pitch of the rig
    wf: np.ndarray  # (2, 3) cycles per metre walked (lateral, vertical)
    wp: np.ndarray  # (2, 3) rad
    wa: np.ndarray  # (2, 3) m


def carrier(name: str, height: float | None = None) -> Platform:
    """The platform ``name``, carried at ``height`` (m) instead of its own when given: a
    backpack mast, a car roof or a trolley moves like one of them at another height."""
    platform = PLATFORMS[name]
    return platform if height is None else replace(platform, height=float(height))


def draw_gait(rng: np.random.Generator, platform: Platform) -> GaitDraw:
    """Draw a gait (the order of the draws is part of every existing scene's seed stream)."""
    phase0 = rng.uniform(0, 2 * np.pi, size=6)
    tilt = np.deg2rad(rng.uniform(-1, 1, size=2) * platform.base_tilt_deg)
    # slow random wandering: a few random sinusoids (0.1..0.6 cycles per metre walked)
    wf = rng.uniform(0.1, 0.6, size=(2, 3))
    wp = rng.uniform(0, 2 * np.pi, size=(2, 3))
    wa = rng.uniform(0.5, 1.0, size=(2, 3)) * platform.wander / 2
    return GaitDraw(phase0, tilt, wf, wp, wa)


def gait_pose(
    P: Platform,
    gait: GaitDraw,
    g: dict[str, np.ndarray],
    d: np.ndarray,
    env: np.ndarray,
    yaw: np.ndarray | None = None,
) -> np.ndarray:
    """(N, 6) pose: a path point ``g`` (x, y, z, heading, slope) plus the platform's gait.

    ``d`` is the distance walked (it sets the gait phase), ``env`` the normalised speed (the
    oscillations scale with it and vanish at rest), ``yaw`` the rig's yaw before the gait
    oscillation (default: the walking heading).
    """
    phase0, tilt, wf, wp, wa = gait.phase0, gait.tilt, gait.wf, gait.wp, gait.wa
    ph = 2 * np.pi * d / P.stride
    nx, ny = -np.sin(g["heading"]), np.cos(g["heading"])  # left normal
    lat = P.sway * env * np.sin(P.sway_ratio * ph + phase0[0])
    vert = P.bob * env * np.sin(ph + phase0[1]) + P.bob2 * env * np.sin(2 * ph + phase0[2])
    for j in range(3):
        lat = lat + wa[0, j] * env * np.sin(2 * np.pi * wf[0, j] * d + wp[0, j])
        vert = vert + wa[1, j] * env * np.sin(2 * np.pi * wf[1, j] * d + wp[1, j])
    x = g["x"] + lat * nx
    y = g["y"] + lat * ny
    z = g["z"] + P.height + vert
    base = g["heading"] if yaw is None else yaw
    yaw_out = base + np.deg2rad(P.yaw_deg) * env * np.sin(P.sway_ratio * ph + phase0[3])
    pitch = (
        tilt[1]
        - P.follow_slope * np.arctan(g["slope"])
        + np.deg2rad(P.pitch_deg) * env * np.sin(ph + phase0[4])
    )
    roll = tilt[0] + np.deg2rad(P.roll_deg) * env * np.sin(P.sway_ratio * ph + phase0[5])
    return np.stack([x, y, z, yaw_out, pitch, roll], axis=-1)
