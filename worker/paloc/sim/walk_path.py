"""The walking path of a scene: a closed loop of waypoints, rounded, smoothed, by arc length.

A scene gives a few waypoints; the motion needs a path it can follow at any arc length with a
heading, a floor height and a slope. ``Path`` builds that once (circular fillets at the
corners, Gaussian smoothing, a dense uniform resampling) and answers ``at(s)``.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from scipy.ndimage import gaussian_filter1d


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
