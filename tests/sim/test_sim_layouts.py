"""Driver point layouts: offsets, point_step, and what pack_points writes."""

import numpy as np
import pytest

from paloc.sim.point_layouts import LAYOUTS, TIME_FIELDS, pack_points, pointfields


def _offsets(name):
    return {f[0]: (f[1], f[2]) for f in pointfields(LAYOUTS[name])}


def test_ouster_layout_matches_driver():
    d = LAYOUTS["ouster"]
    assert d.itemsize == 48
    assert _offsets("ouster") == {
        "x": (0, 7), "y": (4, 7), "z": (8, 7), "intensity": (16, 7), "t": (20, 6),
        "reflectivity": (24, 4), "ring": (26, 4), "ambient": (28, 4), "range": (32, 6),
    }  # fmt: skip


def test_other_layouts_match_drivers():
    assert LAYOUTS["velodyne"].itemsize == 22
    assert _offsets("velodyne")["time"] == (18, 7)
    assert _offsets("velodyne")["ring"] == (16, 4)
    assert LAYOUTS["hesai"].itemsize == 48
    assert _offsets("hesai")["timestamp"] == (24, 8)
    assert _offsets("hesai")["ring"] == (32, 4)
    assert LAYOUTS["livox"].itemsize == 22
    assert _offsets("livox")["offset_time"] == (18, 6)
    assert _offsets("livox")["line"] == (17, 2)


def test_pack_organized_ouster():
    xyz = np.ones((4, 8, 3))
    xyz[2, 3] = np.nan
    t = np.arange(8) * 0.1 / 8
    a = pack_points("ouster", xyz, t, 12.3)
    assert a.shape == (4, 8) and a.dtype == LAYOUTS["ouster"]
    assert np.isnan(a["x"][2, 3]) and a["range"][2, 3] == 0
    assert a["range"][0, 0] == round(np.sqrt(3) * 1000)
    assert list(a["ring"][:, 0]) == [0, 1, 2, 3]
    assert a["t"][0, 7] == round(t[7] * 1e9)
    assert len(a.tobytes()) == 4 * 8 * 48


@pytest.mark.parametrize("name", sorted(LAYOUTS))
def test_pack_time_fields(name):
    xyz = np.random.default_rng(0).normal(size=(10, 3))
    t = np.linspace(0, 0.099, 10)
    a = pack_points(name, xyz, t, 1000.0, intensity=7.0, ring=2)
    field, unit, ref = TIME_FIELDS[name]
    got = a[field].astype(np.float64)
    if unit == "ns":
        got = got * 1e-9
    if ref == "absolute":
        got = got - 1000.0
    np.testing.assert_allclose(got, t, atol=1e-6)
    np.testing.assert_allclose(a["x"], xyz[:, 0].astype(np.float32))
    assert np.all(a["intensity"] == 7.0)
