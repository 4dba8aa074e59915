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
its exact derivative. All randomness comes from the ``rng`` argument.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
from scipy.ndimage import gaussian_filter1d, minimum_filter1d

from paloc.sim.gait import Platform, draw_gait, gait_pose
from paloc.sim.procedural.path import OpenPath

DT = 0.001  # s, the designed motion's time grid


def smoothstep(u: np.ndarray) -> np.ndarray:
    u = np.clip(u, 0.0, 1.0)
    return u * u * u * (10.0 + u * (-15.0 + 6.0 * u))


def _smoothstep_integral(u: np.ndarray) -> np.ndarray:
    u = np.clip(u, 0.0, 1.0)
    return u**4 * (2.5 + u * (-3.0 + u))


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
class PausePlan:
    start: float | None  # s standing still at the start, None: already walking at t = 0
    preroll: float  # s walked before t = 0 when starting in motion
    middle: list[tuple[str, float, float]]  # (where: corridor/room/any, seconds, target time)
    end: float | None  # s standing at the end, None: still walking at the end


@dataclass
class Leg:
    path: OpenPath
    m: np.ndarray
    sigma: np.ndarray
    yaw_heading: np.ndarray


@dataclass
class Segment:
    kind: str  # "move", "pause", "spin"
    leg: int
    s0: float
    s1: float
    t0: float
    T: float
    v_peak: float = 0.0
    angle: float = 0.0  # spin

    @property
    def t1(self) -> float:
        return self.t0 + self.T


@dataclass
class RouteMotion:
    legs: list[Leg]
    segments: list[Segment]
    offsets: list[float]  # yaw offset per leg (keeps the yaw continuous over turns on the spot)
    swings: list[tuple[float, float, float]] = field(default_factory=list)  # t0, D, amplitude
    info: dict = field(default_factory=dict)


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


def _move_time(sig: float, lim: MotionLimits) -> tuple[float, float]:
    """(duration, peak speed in sigma) of a rest-to-rest move over pseudo-length ``sig``."""
    vpk = min(lim.speed, sig / lim.ramp_time)
    if vpk <= 0:
        return 0.0, 0.0
    return sig / vpk + lim.ramp_time, vpk


def _spin_angle(h0: float, h1: float, rng: np.random.Generator) -> float:
    j = float(np.angle(np.exp(1j * (h1 - h0))))
    if abs(j) > 0.9 * np.pi and rng.random() < 0.5:
        j = j - 2 * np.pi * np.sign(j)  # turn round the other way
    return j


def schedule(
    legs: list[Leg],
    lim: MotionLimits,
    pauses: dict[int, list[tuple[float, float]]],
    plan: PausePlan,
    spins: list[float],
) -> list[Segment]:
    """Moves and holds in time order; ``pauses[leg]`` holds (s, seconds), ``spins[k]`` the
    angle turned between leg k and k+1."""
    segs: list[Segment] = []
    t = -plan.preroll if plan.start is None else 0.0
    if plan.start is not None:
        segs.append(Segment("pause", 0, 0.0, 0.0, 0.0, plan.start))
        t = plan.start
    for k, leg in enumerate(legs):
        stops = sorted(pauses.get(k, [])) + [(leg.path.length, 0.0)]
        s0 = 0.0
        for s_stop, hold in stops:
            sig = float(
                np.interp(s_stop, leg.path.s, leg.sigma) - np.interp(s0, leg.path.s, leg.sigma)
            )
            T, vpk = _move_time(sig, lim)
            if T > 0:
                segs.append(Segment("move", k, s0, s_stop, t, T, vpk))
                t += T
            if hold > 0:
                segs.append(Segment("pause", k, s_stop, s_stop, t, hold))
                t += hold
            s0 = s_stop
        if k < len(legs) - 1:
            ang = spins[k]
            T = 1.875 * abs(ang) / lim.spin_rate
            segs.append(Segment("spin", k, leg.path.length, leg.path.length, t, T, angle=ang))
            t += T
    return segs


def _truncate(
    segs: list[Segment], legs: list[Leg], lim: MotionLimits, t_stop: float
) -> list[Segment]:
    """Cut the timeline so that everything has stopped by ``t_stop`` (the end pause)."""
    out = []
    for sg in segs:
        if sg.t1 <= t_stop:
            out.append(sg)
            continue
        if sg.t0 >= t_stop:
            break
        if sg.kind == "move":
            avail = t_stop - sg.t0
            if avail >= 2 * lim.ramp_time:
                leg = legs[sg.leg]
                sig_full = float(
                    np.interp(sg.s1, leg.path.s, leg.sigma)
                    - np.interp(sg.s0, leg.path.s, leg.sigma)
                )
                sig = min(sig_full, lim.speed * (avail - lim.ramp_time))
                T, vpk = _move_time(sig, lim)
                s1 = float(
                    np.interp(np.interp(sg.s0, leg.path.s, leg.sigma) + sig, leg.sigma, leg.path.s)
                )
                out.append(Segment("move", sg.leg, sg.s0, s1, sg.t0, T, vpk))
        else:
            out.append(sg)  # a hold in progress finishes
        break
    return out


def _good_pause(leg: Leg, s: np.ndarray, region: Callable, kind: str) -> np.ndarray:
    p = leg.path
    n = int(1.5 / p.DS)
    straight = minimum_filter1d((np.abs(p.curvature) < 0.03).astype(np.int8), 2 * n + 1) > 0
    flat = minimum_filter1d((np.abs(p.slope) < 0.01).astype(np.int8), 2 * n + 1) > 0
    i = np.clip(np.searchsorted(p.s, s), 0, len(p.s) - 1)
    ok = straight[i] & flat[i] & (s > 2.5) & (s < p.length - 2.5)
    reg = region(p.xy[i, 0], p.xy[i, 1])
    if kind != "any":
        ok &= reg == kind
    else:
        ok &= reg != ""
    return ok


def _find_pause(
    segs: list[Segment],
    legs: list[Leg],
    pauses: dict[int, list[tuple[float, float]]],
    region: Callable,
    kind: str,
    t_target: float,
    seconds: float,
) -> tuple[int, float] | None:
    """Where to stop for a pause drawn at ``t_target``: the first good point of the wanted
    kind within 30 s after it, else the good point of any kind nearest to it in time;
    (leg, s) or None."""
    best: tuple[float, int, float] | None = None
    for sg in segs:
        if sg.kind != "move" or sg.t0 > seconds - 3.0:
            continue
        leg = legs[sg.leg]
        cand = np.arange(sg.s0, sg.s1, 0.25)
        if len(cand) == 0:
            continue
        t_est = sg.t0 + (cand - sg.s0) / max(sg.s1 - sg.s0, 1e-9) * sg.T  # roughly
        ok = (t_est > 2.0) & (t_est < seconds - 3.0)
        for s_o, _ in pauses.get(sg.leg, []):
            ok &= np.abs(cand - s_o) > 3.0
        want = ok & (t_est >= t_target) & (t_est < t_target + 30.0)
        if want.any():
            want &= _good_pause(leg, cand, region, kind)
            if want.any():
                return sg.leg, float(cand[np.argmax(want)])
        ok &= _good_pause(leg, cand, region, "any")
        if ok.any():
            i = int(np.argmin(np.where(ok, np.abs(t_est - t_target), np.inf)))
            if best is None or abs(t_est[i] - t_target) < best[0]:
                best = (float(abs(t_est[i] - t_target)), sg.leg, float(cand[i]))
    return None if best is None else (best[1], best[2])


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
        _spin_angle(float(legs[k].yaw_heading[-1]), float(legs[k + 1].yaw_heading[0]), rng)
        for k in range(len(legs) - 1)
    ]
    pauses: dict[int, list[tuple[float, float]]] = {}
    segs = schedule(legs, lim, pauses, plan, spins)
    placed_mid = []
    for kind, dur, t_target in plan.middle:
        hit = _find_pause(segs, legs, pauses, region, kind, t_target, seconds)
        if hit is None:
            continue
        pauses.setdefault(hit[0], []).append((hit[1], dur))
        placed_mid.append((kind, dur, hit))
        segs = schedule(legs, lim, pauses, plan, spins)
    if plan.end is not None:
        segs = _truncate(segs, legs, lim, seconds - plan.end)
    # offsets that keep the yaw continuous over the turns on the spot
    offsets = [0.0]
    for k in range(len(legs) - 1):
        end = float(legs[k].yaw_heading[-1]) + offsets[k] + spins[k]
        offsets.append(end - float(legs[k + 1].yaw_heading[0]))
    motion = RouteMotion(legs, segs, offsets)
    if swings_per_minute > 0:
        motion.swings = _draw_swings(motion, lim, seconds, swings_per_minute, rng)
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


def _draw_swings(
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
