"""How high the sensor is carried: from the ground the first scan sees below it.

The start search places its hypotheses at this height above every floor of the map. A fixed
height fits one carrier: a handheld rig at 1.35 m, a quadruped at 0.5, a backpack mast at
1.9, a car roof at 2 m; hypotheses 0.85 m off it leave the probe above or below the map and
the search never comes near the true pose. A spinning LiDAR's lower beams hit the ground all
round the sensor, so the levelled scan's densest height band below the sensor is the ground
in almost every start (a car park, a street, a hall); where no such band stands out (a
sensor facing up, a scan clipped below) the search tries ``InitConfig.fallback_heights``.
"""

from __future__ import annotations

import numpy as np

BAND = 0.05  # m: height bins of the ground search
SECTOR = np.radians(1.0)  # azimuth bins of the polar grid
RANGE_BIN = 0.25  # m: horizontal-range bins of the polar grid
MIN_RADIUS, MAX_RADIUS = 0.5, 30.0  # m, horizontal: ground points used
MIN_BELOW = 0.15  # m: points less far below the sensor are not its ground
MIN_CELLS = 60  # polar cells the ground band must cover
MIN_DEPTH = 1.5  # ... and range bins per azimuth sector on average (a wall has one)


def ground_height(points_body: np.ndarray, R_level: np.ndarray, max_height: float) -> float | None:
    """Height (m) of the sensor above the ground under it, or None when the scan shows none.

    ``R_level`` levels the body frame (roll and pitch from gravity). The ground is the lowest
    5 cm height band below the sensor that is a horizontal surface on a polar grid (1 degree
    of azimuth by 0.25 m of horizontal range): it covers ``MIN_CELLS`` cells and 1.5 range
    cells per direction, since a horizontal surface holds points at several ranges in one
    direction, one per beam that reaches it, while a wall's band holds one range per
    direction. Counting points picks a wall instead: the densest band of a 16-beam sensor
    2.4 m up in a hall is 2 m above the floor, where its near-horizontal beams cross the
    walls. The height is the mean of the points within one band of the chosen band's
    centre, so the bin edges do not round it.
    """
    p = np.asarray(points_body, dtype=np.float64)[:, :3] @ R_level.T
    horiz = np.hypot(p[:, 0], p[:, 1])
    z = p[:, 2]
    below = (horiz > MIN_RADIUS) & (horiz < MAX_RADIUS) & (z < -MIN_BELOW) & (z > -max_height)
    if below.sum() < MIN_CELLS:
        return None
    zb = z[below]
    band = np.floor((zb + max_height) / BAND).astype(np.int64)
    sector = np.floor((np.arctan2(p[below, 1], p[below, 0]) + np.pi) / SECTOR).astype(np.int64)
    ring = np.floor(horiz[below] / RANGE_BIN).astype(np.int64)
    n_sectors, n_rings = int(2 * np.pi / SECTOR) + 1, int(MAX_RADIUS / RANGE_BIN) + 1
    cells = np.unique((band * n_sectors + sector) * n_rings + ring)
    cell_band = cells // (n_sectors * n_rings)
    bands, covered = np.unique(cell_band, return_counts=True)
    sectors = np.unique(cells // n_rings)  # (band, sector) pairs
    _, per_band_sectors = np.unique(sectors // n_sectors, return_counts=True)
    surface = np.flatnonzero((covered >= MIN_CELLS) & (covered >= MIN_DEPTH * per_band_sectors))
    if len(surface) == 0:
        return None
    centre = (bands[surface[0]] + 0.5) * BAND - max_height  # the lowest: tables stand on it
    near = np.abs(zb - centre) <= BAND
    return float(-zb[near].mean())
