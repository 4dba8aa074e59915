"""Look-around yaw swings: drawn on straight stretches while walking, each out to its amplitude
and back in quintic smoothsteps (C2), added to the rig's yaw."""

from __future__ import annotations

import numpy as np

from paloc.sim.procedural.legs import MotionLimits, smoothstep
from paloc.sim.procedural.timeline import RouteMotion


def draw_swings(
    motion: RouteMotion,
    lim: MotionLimits,
    seconds: float,
    per_minute: float,
    rng: np.random.Generator,
) -> list[tuple[float, float, float]]:
    """Look-around yaw swings (out and back) on straight stretches while walking."""
    out: list[tuple[float, float, float]] = []
    n = int(rng.poisson(per_minute * seconds / 60.0))
    moves = [sg for sg in motion.segments if sg.kind == "move" and 2 * lim.ramp_time + 1.0 < sg.T]
    for _ in range(n):
        amp = np.deg2rad(rng.uniform(30.0, 80.0)) * rng.choice([-1.0, 1.0])
        rate = np.deg2rad(rng.uniform(120.0, 230.0))
        D = float(3.75 * abs(amp) / rate)
        for _try in range(30):
            if not moves:
                break
            sg = moves[int(rng.integers(len(moves)))]
            lo, hi = sg.t0 + lim.ramp_time, sg.t1 - lim.ramp_time - D
            if hi <= lo:
                continue
            t0 = float(rng.uniform(lo, hi))
            if t0 < 0.5 or t0 + D > seconds - 0.5:
                continue
            if any(t0 < b + D0 + 0.5 and b < t0 + D + 0.5 for b, D0, _ in out):
                continue
            # straight path over the swing (the rig's own turns must not add up with it)
            leg = motion.legs[sg.leg]
            f0, f1 = (t0 - sg.t0) / sg.T, (t0 + D - sg.t0) / sg.T
            s_a = sg.s0 + max(0.0, f0 - 0.1) * (sg.s1 - sg.s0)
            s_b = sg.s0 + min(1.0, f1 + 0.1) * (sg.s1 - sg.s0)
            i0, i1 = np.searchsorted(leg.path.s, [s_a, s_b])
            dh = np.abs(np.gradient(leg.yaw_heading[i0 : i1 + 1])) / leg.path.DS
            if len(dh) and dh.max() > 0.05:
                continue
            out.append((t0, D, float(amp)))
            break
    return sorted(out)


def swing_offset(t: np.ndarray, swings: list[tuple[float, float, float]]) -> np.ndarray:
    """Yaw added by the swings: out to ``amp`` and back, quintic smoothsteps (C2)."""
    y = np.zeros_like(t)
    for t0, D, amp in swings:
        u = (t - t0) / D
        inside = (u > 0) & (u < 1)
        bump = np.where(u < 0.5, smoothstep(2 * u), smoothstep(2 - 2 * u))
        y = y + np.where(inside, amp * bump, 0.0)
    return y
