"""The carrier's height from the first scan's ground: the densest band below the sensor, not
a table top or a car bonnet, levelled by gravity; none where the scan shows no ground."""

import numpy as np
from scipy.spatial.transform import Rotation

from paloc.engine.carrier_height import ground_height
from paloc.engine.config import InitConfig
from paloc.engine.initialization import search_heights
from paloc.engine.start_search import level_rotation


def _disc(rng, z, r0, r1, n):
    r = np.sqrt(rng.uniform(r0**2, r1**2, n))
    a = rng.uniform(0, 2 * np.pi, n)
    return np.column_stack([r * np.cos(a), r * np.sin(a), np.full(n, z)])


def _ground_scan(rng, height, tilt_deg=(0.0, 0.0)):
    """Ground ``height`` below the sensor, a car bonnet 0.9 m above it and a wall; returned
    in a body frame tilted by ``tilt_deg`` (roll, pitch), with the specific force it reads."""
    pts = np.vstack(
        [
            _disc(rng, -height, 1.0, 18.0, 6000),
            _disc(rng, -height + 0.9, 2.0, 3.5, 1500),  # a bonnet: dense, but smaller
            np.column_stack([rng.uniform(-10, 10, 3000), np.full(3000, 6.0),
                             rng.uniform(-height, 4.0, 3000)]),
        ]
    )  # fmt: skip
    pts += rng.normal(scale=0.02, size=pts.shape)
    R = Rotation.from_euler("xy", tilt_deg, degrees=True).as_matrix()  # body -> level
    return pts @ R, R.T @ np.array([0.0, 0.0, 9.81])


def test_ground_height_of_carriers_from_a_quadruped_to_a_car_roof():
    rng = np.random.default_rng(0)
    for height in (0.3, 0.55, 1.35, 1.85, 2.5):
        scan, acc = _ground_scan(rng, height, tilt_deg=(4.0, -6.0))
        h = ground_height(scan, level_rotation(acc), InitConfig().max_height)
        assert h is not None and abs(h - height) < 0.02, (height, h)


def test_no_ground_below_falls_back_to_every_height():
    rng = np.random.default_rng(1)
    scan = np.column_stack([rng.uniform(-10, 10, 5000), np.full(5000, 6.0),
                            rng.uniform(-1.0, 4.0, 5000)])  # fmt: skip
    R0 = level_rotation(np.array([0.0, 0.0, 9.81]))
    assert ground_height(scan, R0, 3.0) is None
    cfg = InitConfig()
    assert search_heights(scan, R0, cfg) == (cfg.fallback_heights, "fallback")
    assert search_heights(scan, R0, InitConfig(height=1.2)) == ([1.2], "config")
