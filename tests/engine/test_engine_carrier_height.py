"""The first scan's ground plane: the carrier's height and a second "up", not a table top, a
car bonnet or a wall; the height under the sensor on a sloped street; none where the scan
shows no ground."""

import numpy as np
from scipy.spatial.transform import Rotation

from paloc.engine.carrier_height import ground_plane
from paloc.engine.config import InitConfig
from paloc.engine.start_search import search_setup


def _disc(rng, r0, r1, n):
    r = np.sqrt(rng.uniform(r0**2, r1**2, n))
    a = rng.uniform(0, 2 * np.pi, n)
    return np.column_stack([r * np.cos(a), r * np.sin(a)])


def _ground_scan(rng, height, tilt_deg=(0.0, 0.0), slope=0.0):
    """Ground ``height`` below the sensor (rising by ``slope`` along x), a car bonnet 0.9 m
    above it and a wall, in a body frame tilted by ``tilt_deg`` (roll, pitch)."""
    g = _disc(rng, 1.0, 18.0, 6000)
    bonnet = _disc(rng, 2.0, 3.5, 1500)
    pts = np.vstack(
        [
            np.column_stack([g, -height + slope * g[:, 0]]),
            np.column_stack([bonnet, np.full(len(bonnet), -height + 0.9)]),
            np.column_stack([rng.uniform(-10, 10, 3000), np.full(3000, 6.0),
                             rng.uniform(-height, 4.0, 3000)]),
        ]
    )  # fmt: skip
    pts += rng.normal(scale=0.02, size=pts.shape)
    R = Rotation.from_euler("xy", tilt_deg, degrees=True).as_matrix()  # body -> level
    return pts @ R, R.T @ np.array([0.0, 0.0, 1.0])


def test_ground_of_carriers_from_a_quadruped_to_a_car_roof():
    rng = np.random.default_rng(0)
    for height in (0.3, 0.55, 1.35, 1.85, 2.5):
        scan, up = _ground_scan(rng, height, tilt_deg=(4.0, -6.0))
        plane = ground_plane(scan, up, InitConfig().max_height)
        assert plane is not None and abs(plane.height - height) < 0.02, (height, plane)
        assert np.degrees(np.arccos(plane.normal @ up)) < 0.5


def test_height_under_the_sensor_on_a_sloped_street():
    """A 6 % slope puts the ground rings 10 m away 0.6 m above or below the sensor's foot."""
    rng = np.random.default_rng(2)
    scan, _ = _ground_scan(rng, 1.85, slope=0.06)
    plane = ground_plane(scan, np.array([0.0, 0.0, 1.0]), 3.0)
    level_height = 1.85 / np.sqrt(1 + 0.06**2)  # the distance to the sloped plane
    assert abs(plane.height - level_height) < 0.02
    assert abs(np.degrees(np.arccos(plane.normal[2])) - np.degrees(np.arctan(0.06))) < 0.3


def test_a_start_in_motion_searches_the_ground_s_up_too():
    """A car pulling away: the accelerometer's up is tilted by 20 degrees; the ground's is
    searched beside it."""
    rng = np.random.default_rng(3)
    scan, up = _ground_scan(rng, 2.0)
    acc = 9.81 * up + np.array([3.6, 0.0, 0.0])
    setup = search_setup(scan, acc, InitConfig())
    assert setup.up_sources == ["accelerometer", "scan ground"]
    assert setup.height_source == "scan ground" and abs(setup.heights[0] - 2.0) < 0.02
    level = setup.rotations[1]
    assert np.linalg.norm(level @ up - [0.0, 0.0, 1.0]) < 0.01
    still = search_setup(scan, 9.81 * up, InitConfig())
    assert still.up_sources == ["accelerometer"]


def test_no_ground_below_falls_back_to_every_height():
    rng = np.random.default_rng(1)
    scan = np.column_stack([rng.uniform(-10, 10, 5000), np.full(5000, 6.0),
                            rng.uniform(-1.0, 4.0, 5000)])  # fmt: skip
    up = np.array([0.0, 0.0, 9.81])
    assert ground_plane(scan, up, 3.0) is None
    cfg = InitConfig()
    setup = search_setup(scan, up, cfg)
    assert (setup.heights, setup.height_source) == (cfg.fallback_heights, "fallback")
    fixed = search_setup(scan, up, InitConfig(height=1.2))
    assert (fixed.heights, fixed.height_source) == ([1.2], "config")
