"""The timeline of a motion along a route: moves from rest to rest, stationary pauses and turns
on the spot at the cusps between legs, in time order.

Pauses are placed at the start (or the sequence starts already walking), at drawn times on
straight level stretches of a corridor or a room (``find_pause``), and at the end, where the
timeline is cut so that everything has stopped (``truncate``).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
from scipy.ndimage import minimum_filter1d

from paloc.sim.procedural.legs import Leg, MotionLimits


@dataclass
class PausePlan:
    start: float | None  # s standing still at the start, None: already walking at t = 0
    preroll: float  # s walked before t = 0 when starting in motion
    middle: list[tuple[str, float, float]]  # (where: corridor/room/any, seconds, target time)
    end: float | None  # s standing at the end, None: still walking at the end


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


def _move_time(sig: float, lim: MotionLimits) -> tuple[float, float]:
    """(duration, peak speed in sigma) of a rest-to-rest move over pseudo-length ``sig``."""
    vpk = min(lim.speed, sig / lim.ramp_time)
    if vpk <= 0:
        return 0.0, 0.0
    return sig / vpk + lim.ramp_time, vpk


def spin_angle(h0: float, h1: float, rng: np.random.Generator) -> float:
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


def truncate(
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


def find_pause(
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
