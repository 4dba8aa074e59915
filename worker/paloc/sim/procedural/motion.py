"""Motion along a route: a timeline of walks, stationary pauses and turns on the spot, plus the
platform's gait, look-around yaw swings and (handheld) a rig that turns into corners ahead of
the path.

The route's legs (pieces between cusps, ``route.Route.legs``) become ``OpenPath``s. Along a leg
the speed is ``v_cruise * m(s)`` with ``m`` <= 1 set by the curvature (lateral acceleration,
yaw rate), by stairs and ramps, then eroded and smoothed so it is smooth and never above the
limits. Each *move* (from rest to rest) runs a quintic-smoothstep speed window in the
pseudo-arc-length sigma = int ds / m(s), which makes ds/dt = m(s) v_peak w(t) exact and the
distance exactly the move's length. Between moves the walker holds: a pause (nothing moves,
so the spline is exactly constant there) or a turn on the spot at a cusp (only the yaw moves,
a quintic smoothstep). Pauses are placed at the start (or the sequence starts already walking),
at drawn times on straight level stretches of a corridor or a room, and at the end.

``design_route_motion`` returns the pose function t -> (x, y, z, yaw, pitch, roll) that
``SplineTrajectory`` samples, so the ground truth stays the exact degree-5 B-spline and the IMU
its exact derivative. All randomness comes from the ``rng`` argument. The pieces: ``legs`` (the
speed factor, the rig's heading, sigma), ``timeline`` (moves, pauses, turns on the spot) and
``swings``; this module designs them in order and samples the result on a 1 ms grid.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from paloc.sim.gait import Platform, draw_gait, gait_pose
from paloc.sim.procedural.legs import MotionLimits, make_legs, smoothstep
from paloc.sim.procedural.path import OpenPath
from paloc.sim.procedural.swings import draw_swings, swing_offset
from paloc.sim.procedural.timeline import (
    PausePlan,
    RouteMotion,
    find_pause,
    schedule,
    spin_angle,
    truncate,
)

__all__ = ["MotionLimits", "PausePlan", "RouteMotion", "design_route_motion"]

DT = 0.001  # s, the designed motion's time grid


def _smoothstep_integral(u: np.ndarray) -> np.ndarray:
    u = np.clip(u, 0.0, 1.0)
    return u**4 * (2.5 + u * (-3.0 + u))


def design_route_motion(
    paths: list[OpenPath],
    platform: Platform,
    lim: MotionLimits,
    plan: PausePlan,
    seconds: float,
    rng: np.random.Generator,
    region: Callable[[np.ndarray, np.ndarray], np.ndarray],
    swings_per_minute: float = 0.0,
) -> tuple[Callable[[np.ndarray], np.ndarray], RouteMotion]:
    """Pose function and the designed timeline; ``region(x, y)`` says "corridor", "room" or ""."""
    legs = make_legs(paths, lim)
    spins = [
        spin_angle(float(legs[k].yaw_heading[-1]), float(legs[k + 1].yaw_heading[0]), rng)
        for k in range(len(legs) - 1)
    ]
    pauses: dict[int, list[tuple[float, float]]] = {}
    segs = schedule(legs, lim, pauses, plan, spins)
    placed_mid = []
    for kind, dur, t_target in plan.middle:
        hit = find_pause(segs, legs, pauses, region, kind, t_target, seconds)
        if hit is None:
            continue
        pauses.setdefault(hit[0], []).append((hit[1], dur))
        placed_mid.append((kind, dur, hit))
        segs = schedule(legs, lim, pauses, plan, spins)
    if plan.end is not None:
        segs = truncate(segs, legs, lim, seconds - plan.end)
    # offsets that keep the yaw continuous over the turns on the spot
    offsets = [0.0]
    for k in range(len(legs) - 1):
        end = float(legs[k].yaw_heading[-1]) + offsets[k] + spins[k]
        offsets.append(end - float(legs[k + 1].yaw_heading[0]))
    motion = RouteMotion(legs, segs, offsets)
    if swings_per_minute > 0:
        motion.swings = draw_swings(motion, lim, seconds, swings_per_minute, rng)
    gait = draw_gait(rng, platform)
    grid, arrays = _fill(motion, lim, seconds)
    P = platform

    def pose(t: np.ndarray) -> np.ndarray:
        t = np.asarray(t, dtype=np.float64)
        a = {k: np.interp(t, grid, v) for k, v in arrays.items()}
        g = {"x": a["x"], "y": a["y"], "z": a["z"], "heading": a["hw"], "slope": a["slope"]}
        return gait_pose(P, gait, g, a["d"], a["env"], yaw=a["yaw"])

    motion.info = {
        "gait_frequency_hz": lim.speed / P.stride,
        "base_roll_deg": float(np.rad2deg(gait.tilt[0])),
        "base_pitch_deg": float(np.rad2deg(gait.tilt[1])),
        "pauses_placed": len(placed_mid),
    }
    return pose, motion


def _fill(motion: RouteMotion, lim: MotionLimits, seconds: float) -> tuple[np.ndarray, dict]:
    segs, legs, off = motion.segments, motion.legs, motion.offsets
    t_first = min(0.0, segs[0].t0) if segs else 0.0
    grid = np.arange(np.floor(t_first) - 1.0, seconds + 1.0 + DT / 2, DT)
    n = len(grid)
    A = {k: np.zeros(n) for k in ("x", "y", "z", "hw", "yaw", "slope", "d", "env")}

    def state(leg: int, s: np.ndarray) -> dict:
        p = legs[leg].path
        g = p.at(s)
        g["yaw"] = np.interp(np.clip(s, 0, p.length), p.s, legs[leg].yaw_heading) + off[leg]
        g["hw"] = g["heading"] + off[leg]
        return g

    def put(idx: np.ndarray, g: dict, d: np.ndarray, env: np.ndarray) -> None:
        for k in ("x", "y", "z", "hw", "yaw", "slope"):
            A[k][idx] = g[k]
        A["d"][idx] = d
        A["env"][idx] = env

    d0 = 0.0
    cover = np.zeros(n, dtype=bool)
    first = segs[0]
    last_state = (first.leg, first.s0, 0.0, 0.0)
    for sg in segs:
        idx = np.flatnonzero((grid >= sg.t0) & (grid < sg.t1))
        tau = grid[idx] - sg.t0
        if sg.kind == "move":
            leg = legs[sg.leg]
            Tr, T = lim.ramp_time, sg.T
            v = sg.v_peak
            sig = np.where(
                tau <= Tr,
                v * Tr * _smoothstep_integral(tau / Tr),
                np.where(
                    tau < T - Tr,
                    v * (Tr / 2 + (tau - Tr)),
                    v * (T - Tr - Tr * _smoothstep_integral((T - tau) / Tr)),
                ),
            )
            w = np.minimum(smoothstep(tau / Tr), smoothstep((T - tau) / Tr))
            sig0 = float(np.interp(sg.s0, leg.path.s, leg.sigma))
            s = np.interp(sig0 + sig, leg.sigma, leg.path.s)
            s = np.minimum(s, sg.s1)
            env = np.interp(s, leg.path.s, leg.m) * v * w / lim.speed
            put(idx, state(sg.leg, s), d0 + (s - sg.s0), env)
            d0 += sg.s1 - sg.s0
            last_state = (sg.leg, sg.s1, 0.0, d0)
        else:
            g = state(sg.leg, np.full(len(idx), sg.s0))
            if sg.kind == "spin":
                g["yaw"] = g["yaw"] + sg.angle * smoothstep(tau / sg.T)
            put(idx, g, np.full(len(idx), d0), np.zeros(len(idx)))
            last_state = (
                sg.leg + (1 if sg.kind == "spin" else 0),
                0.0 if sg.kind == "spin" else sg.s0,
                0.0,
                d0,
            )
        cover[idx] = True
    # before the first segment and after the last one: at rest
    pre = np.flatnonzero(grid < first.t0)
    put(pre, state(first.leg, np.full(len(pre), first.s0)), np.zeros(len(pre)), np.zeros(len(pre)))
    post = np.flatnonzero(~cover & (grid >= first.t0))
    leg, s_end, _, d_end = last_state
    leg = min(leg, len(legs) - 1)
    put(post, state(leg, np.full(len(post), s_end)), np.full(len(post), d_end), np.zeros(len(post)))
    A["yaw"] = A["yaw"] + swing_offset(grid, motion.swings)
    return grid, A
