"""Smooth 6-DoF body (IMU) trajectories for a handheld rig or a quadruped walking a scene path.

The motion is *designed* from a walking path (a closed loop of waypoints, rounded and smoothed),
a speed profile with stationary periods and gait oscillations (bobbing, sway, roll/pitch shake),
and is then represented exactly by a degree-5 B-spline in (x, y, z, yaw, pitch, roll) whose
control points are the designed motion sampled on a uniform knot grid (Schoenberg's variation
diminishing approximation). The B-spline *is* the ground truth: position, velocity and
acceleration, the Euler angles and their rates are its analytic derivatives, so the simulated IMU
is exactly consistent with the poses. Where the designed motion stands still, the control points
are identical and the spline is exactly constant (``stationary_intervals``).

Rotation convention: R_world_body = Rz(yaw) @ Ry(pitch) @ Rx(roll) (scipy ``"ZYX"``).
Time is relative to the sequence start (seconds); the world frame has z up.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
from scipy.interpolate import BSpline
from scipy.ndimage import gaussian_filter1d

from paloc.core.geometry import euler_to_matrix

DEGREE = 5


# --------------------------------------------------------------------------------------------
# paths
# --------------------------------------------------------------------------------------------
@dataclass
class PathSpec:
    """A closed walking loop in the world xy plane, given by waypoints (metres)."""

    waypoints: np.ndarray  # (M, 2)
    anchor: tuple[float, float]  # where the middle stop is (nearest point of the loop)
    ground: Callable[[np.ndarray, np.ndarray], np.ndarray] | None = None  # z of the floor at x, y
    corner_radius: float = 1.5
    smooth_sigma: float = 0.4  # m, Gaussian smoothing of the rounded polyline


class Path:
    """Arc-length parametrised, smoothed closed loop; ``at(s)`` wraps s modulo the length."""

    DS = 0.01

    def __init__(self, spec: PathSpec):
        pts = _rounded_loop(np.asarray(spec.waypoints, dtype=np.float64), spec.corner_radius)
        pts = _resample_closed(pts, self.DS)
        sig = spec.smooth_sigma / self.DS
        if sig > 0:
            pts = np.stack(
                [gaussian_filter1d(pts[:, i], sig, mode="wrap") for i in range(2)], axis=1
            )
            pts = _resample_closed(pts, self.DS)
        self.xy = pts
        seg = np.linalg.norm(np.diff(np.vstack([pts, pts[:1]]), axis=0), axis=1)
        self.length = float(seg.sum())
        self.s = np.concatenate([[0.0], np.cumsum(seg)[:-1]])
        d = np.gradient(np.vstack([pts[-2:], pts, pts[:2]]), axis=0)[2:-2]
        heading = np.unwrap(np.arctan2(d[:, 1], d[:, 0]))
        self.heading = heading
        self.turns = (heading[-1] - heading[0] + (heading[1] - heading[0])) / (2 * np.pi)
        if spec.ground is not None:
            z = np.asarray(spec.ground(pts[:, 0], pts[:, 1]), dtype=np.float64)
            z = gaussian_filter1d(z, 0.5 / self.DS, mode="wrap")
        else:
            z = np.zeros(len(pts))
        self.z = z
        dz = np.gradient(np.concatenate([z[-1:], z, z[:1]]))[1:-1] / self.DS
        self.slope = dz
        ax, ay = spec.anchor
        self.anchor_s = float(self.s[np.argmin(np.hypot(pts[:, 0] - ax, pts[:, 1] - ay))])

    def at(self, s: np.ndarray) -> dict[str, np.ndarray]:
        s = np.asarray(s, dtype=np.float64)
        k = np.floor(s / self.length)
        u = s - k * self.length
        sp = np.append(self.s, self.length)

        def interp(v: np.ndarray, wrap: float = 0.0) -> np.ndarray:
            return np.interp(u, sp, np.append(v, v[0] + wrap))

        total_turn = 2 * np.pi * round(self.turns)
        return {
            "x": interp(self.xy[:, 0]),
            "y": interp(self.xy[:, 1]),
            "z": interp(self.z),
            "heading": interp(self.heading, total_turn) + k * total_turn,
            "slope": interp(self.slope),
        }


def fillet_arc(p_prev: np.ndarray, p: np.ndarray, p_next: np.ndarray, radius: float) -> np.ndarray:
    """The corner at ``p`` replaced by a circular arc of ``radius`` (at most 45 % of either
    leg is used), sampled every 2 cm; (1, 2) ``p`` itself where the polyline goes straight on."""
    a, b = p - p_prev, p_next - p
    la, lb = np.linalg.norm(a), np.linalg.norm(b)
    a, b = a / la, b / lb
    cross = a[0] * b[1] - a[1] * b[0]
    ang = np.arctan2(cross, float(np.dot(a, b)))
    if abs(ang) < 1e-6:
        return p[None]
    r = min(radius, 0.45 * min(la, lb) / np.tan(abs(ang) / 2))
    d = r * np.tan(abs(ang) / 2)
    t0 = p - a * d
    normal = np.array([-a[1], a[0]]) * np.sign(cross)
    c = t0 + normal * r
    start = np.arctan2(t0[1] - c[1], t0[0] - c[0])
    m = max(8, int(np.ceil(abs(ang) * r / 0.02)))
    th = start + np.sign(cross) * np.linspace(0, abs(ang), m)
    return np.stack([c[0] + r * np.cos(th), c[1] + r * np.sin(th)], axis=1)


def _rounded_loop(wp: np.ndarray, radius: float) -> np.ndarray:
    """Closed polyline with circular fillets at the corners, densely sampled."""
    n = len(wp)
    out = []
    for i in range(n):
        out.extend(fillet_arc(wp[i - 1], wp[i], wp[(i + 1) % n], radius))
    return np.asarray(out)


def _resample_closed(pts: np.ndarray, ds: float) -> np.ndarray:
    closed = np.vstack([pts, pts[:1]])
    seg = np.linalg.norm(np.diff(closed, axis=0), axis=1)
    keep = np.concatenate([[True], seg > 1e-9])
    closed = closed[keep]
    seg = np.linalg.norm(np.diff(closed, axis=0), axis=1)
    s = np.concatenate([[0.0], np.cumsum(seg)])
    n = max(16, int(round(s[-1] / ds)))
    su = np.linspace(0.0, s[-1], n, endpoint=False)
    return np.stack([np.interp(su, s, closed[:, 0]), np.interp(su, s, closed[:, 1])], axis=1)


# --------------------------------------------------------------------------------------------
# platforms
# --------------------------------------------------------------------------------------------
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


# --------------------------------------------------------------------------------------------
# motion design
# --------------------------------------------------------------------------------------------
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


@dataclass(frozen=True)
class GaitDraw:
    """The random part of a platform's gait: phases, fixed tilt, slow wander sinusoids."""

    phase0: np.ndarray  # (6,) rad
    tilt: np.ndarray  # (2,) rad: roll, pitch of the rig
    wf: np.ndarray  # (2, 3) cycles per metre walked (lateral, vertical)
    wp: np.ndarray  # (2, 3) rad
    wa: np.ndarray  # (2, 3) m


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


# --------------------------------------------------------------------------------------------
# the exact trajectory
# --------------------------------------------------------------------------------------------
def body_rates(ang: np.ndarray, dang: np.ndarray) -> np.ndarray:
    """Body-frame angular velocity from ZYX Euler angles and their time derivatives."""
    _, p, r = ang[..., 0], ang[..., 1], ang[..., 2]
    dy, dp, dr = dang[..., 0], dang[..., 1], dang[..., 2]
    wx = dr - dy * np.sin(p)
    wy = dp * np.cos(r) + dy * np.sin(r) * np.cos(p)
    wz = -dp * np.sin(r) + dy * np.cos(r) * np.cos(p)
    return np.stack([wx, wy, wz], axis=-1)


class SplineTrajectory:
    """Degree-5 uniform B-spline in (x, y, z, yaw, pitch, roll); exact derivatives."""

    def __init__(
        self,
        pose_fn: Callable[[np.ndarray], np.ndarray],
        t0: float,
        t1: float,
        knot_dt: float = 0.01,
    ):
        k = DEGREE
        h = float(knot_dt)
        pad = (k + 2) * h
        n_int = int(np.ceil((t1 - t0 + 2 * pad) / h))
        start = t0 - pad
        knots = start + h * np.arange(n_int + 2 * k + 1)
        n_ctrl = len(knots) - k - 1
        greville = np.array([knots[i + 1 : i + k + 1].mean() for i in range(n_ctrl)])
        ctrl = pose_fn(greville)
        self.knot_dt = h
        self.t0, self.t1 = t0, t1
        self.knots, self.ctrl, self.greville = knots, ctrl, greville
        self.spline = BSpline(knots, ctrl, k, extrapolate=False)
        self._d1 = self.spline.derivative(1)
        self._d2 = self.spline.derivative(2)

    # -- evaluation ----------------------------------------------------------------------------
    def state(self, t: np.ndarray) -> np.ndarray:
        return self.spline(np.asarray(t, dtype=np.float64))

    def pose(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(R_world_body (N, 3, 3), p_world_body (N, 3))."""
        s = self.state(t)
        return euler_to_matrix(s[..., 3:]), s[..., :3]

    def velocity(self, t: np.ndarray) -> np.ndarray:
        return self._d1(np.asarray(t, dtype=np.float64))[..., :3]

    def imu(self, t: np.ndarray, gravity: float) -> tuple[np.ndarray, np.ndarray]:
        """True specific force and angular velocity in the body frame, (N, 3) each."""
        t = np.asarray(t, dtype=np.float64)
        s, ds, dds = self.spline(t), self._d1(t), self._d2(t)
        R = euler_to_matrix(s[..., 3:])
        acc_w = dds[..., :3].copy()
        acc_w[..., 2] += gravity  # a - g with g = (0, 0, -gravity)
        f_b = np.einsum("...ji,...j->...i", R, acc_w)
        w_b = body_rates(s[..., 3:], ds[..., 3:])
        return f_b, w_b

    def stationary_intervals(self, tol: float = 0.0, min_length: float = 1.0) -> list[tuple]:
        """Intervals [a, b] (relative s) where the spline is exactly constant (all 6 channels)."""
        k = DEGREE
        same = np.all(np.abs(np.diff(self.ctrl, axis=0)) <= tol, axis=1)  # c_i == c_{i+1}
        out = []
        # knot span j (t_j .. t_{j+1}), j in [k, n_ctrl-1], depends on c_{j-k} .. c_j
        n_ctrl = len(self.ctrl)
        run = np.zeros(n_ctrl, dtype=bool)  # run[j]: c_{j-k} .. c_j all equal
        for j in range(k, n_ctrl):
            run[j] = bool(np.all(same[j - k : j]))
        j = k
        while j < n_ctrl:
            if run[j]:
                j0 = j
                while j + 1 < n_ctrl and run[j + 1]:
                    j += 1
                a = max(self.knots[j0], self.t0)
                b = min(self.knots[j + 1], self.t1)
                if b - a >= min_length:
                    out.append((float(a), float(b)))
            j += 1
        return out
