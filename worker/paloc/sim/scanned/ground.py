"""The walking surface under a point of a scanned world: the lowest surface below it.

A ray cast down from above everything passes tree crowns, awnings and car roofs before it
reaches the ground, so the first hit is not the ground; the lowest hit is (a Poisson sheet
under the real ground would only make the route check stricter: the real ground is then
something standing in the walker's way, and the candidate is refused).
"""

from __future__ import annotations

import numpy as np

from paloc.sim.raycaster import Raycaster


class Ground:
    """``z(x, y)``: the height of the lowest mesh surface under each (x, y), NaN where none."""

    def __init__(self, raycaster: Raycaster, top: float):
        self.raycaster = raycaster
        self.top = float(top)

    def z(self, x: np.ndarray, y: np.ndarray) -> np.ndarray:
        o3d = self.raycaster._o3d
        x = np.asarray(x, dtype=np.float64).reshape(-1)
        y = np.asarray(y, dtype=np.float64).reshape(-1)
        rays = np.zeros((len(x), 6), dtype=np.float32)
        rays[:, 0], rays[:, 1], rays[:, 2] = x, y, self.top
        rays[:, 5] = -1.0
        hits = self.raycaster.scene.list_intersections(o3d.core.Tensor(rays))
        ray = hits["ray_ids"].numpy().astype(np.int64)
        t = hits["t_hit"].numpy().astype(np.float64)
        far = np.full(len(x), -np.inf)
        np.maximum.at(far, ray, t)
        return np.where(np.isfinite(far), self.top - far, np.nan)

    __call__ = z
