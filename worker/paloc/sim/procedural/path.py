"""Open walking paths: a polyline with a corner radius per vertex, rounded, smoothed and
arc-length parametrised, with the floor height under it (ramps, stairs, decks).

The closed-loop ``trajectory.Path`` of the fixed scenes wraps around; a route leg is open, its
two ends are where the walker stands still (a turn on the spot or the end of the route), so the
ends are pinned exactly after smoothing and the heading there is the end segment's direction.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
from scipy.ndimage import gaussian_filter1d

from paloc.sim.walk_path import fillet_arc


def _resample_open(pts: np.ndarray, ds: float) -> np.ndarray:
    seg = np.linalg.norm(np.diff(pts, axis=0), axis=1)
    keep = np.concatenate([[True], seg > 1e-9])
    pts = pts[keep]
    s = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(pts, axis=0), axis=1))])
    n = max(2, int(round(s[-1] / ds)) + 1)
    su = np.linspace(0.0, s[-1], n)
    return np.stack([np.interp(su, s, pts[:, 0]), np.interp(su, s, pts[:, 1])], axis=1)


class OpenPath:
    """``at(s)`` for s in [0, length] (clamped): x, y, z, heading, slope; plus curvature."""

    DS = 0.01

    def __init__(
        self,
        vertices: np.ndarray,
        radii: np.ndarray,
        floor_z: Callable[[np.ndarray, np.ndarray], np.ndarray],
        smooth_sigma: float = 0.15,
        z_sigma: float = 0.3,
    ):
        wp = np.asarray(vertices, dtype=np.float64)
        pieces = [wp[:1]]
        for i in range(1, len(wp) - 1):
            pieces.append(fillet_arc(wp[i - 1], wp[i], wp[i + 1], float(radii[i])))
        pieces.append(wp[-1:])
        pts = _resample_open(np.vstack(pieces), self.DS)
        if smooth_sigma > 0 and len(pts) > 8:
            sm = np.stack(
                [
                    gaussian_filter1d(pts[:, i], smooth_sigma / self.DS, mode="nearest")
                    for i in range(2)
                ],
                axis=1,
            )
            s = np.arange(len(pts)) * self.DS
            w0 = np.clip(1.0 - s / 1.0, 0.0, 1.0)[:, None]
            w1 = np.clip(1.0 - (s[-1] - s) / 1.0, 0.0, 1.0)[:, None]
            sm = sm + w0 * (pts[0] - sm[0]) + w1 * (pts[-1] - sm[-1])  # pin the ends
            pts = _resample_open(sm, self.DS)
        self.xy = pts
        seg = np.linalg.norm(np.diff(pts, axis=0), axis=1)
        self.s = np.concatenate([[0.0], np.cumsum(seg)])
        self.length = float(self.s[-1])
        d = np.gradient(pts, axis=0)
        self.heading = np.unwrap(np.arctan2(d[:, 1], d[:, 0]))
        self.curvature = np.gradient(self.heading) / self.DS
        z = np.asarray(floor_z(pts[:, 0], pts[:, 1]), dtype=np.float64)
        self.floor = z
        if z_sigma > 0:
            z = gaussian_filter1d(z, z_sigma / self.DS, mode="nearest")
        self.z = z
        self.slope = np.gradient(z) / self.DS

    def at(self, s: np.ndarray, heading: np.ndarray | None = None) -> dict[str, np.ndarray]:
        u = np.clip(np.asarray(s, dtype=np.float64), 0.0, self.length)
        h = self.heading if heading is None else heading
        return {
            "x": np.interp(u, self.s, self.xy[:, 0]),
            "y": np.interp(u, self.s, self.xy[:, 1]),
            "z": np.interp(u, self.s, self.z),
            "heading": np.interp(u, self.s, h),
            "slope": np.interp(u, self.s, self.slope),
        }
