"""Readers on a full simulated sequence (``paloc.sim.simulate``): every format, map and GT agree."""

from __future__ import annotations

import json

import numpy as np
import pytest

from paloc.io.bag_reader import SequenceReader
from paloc.io.map_loader import load_map

pytestmark = pytest.mark.slow  # one 7.3 s VLP-16 sequence in three formats: ~10 s to simulate


@pytest.fixture(scope="module")
def sequence(tmp_path_factory):
    from paloc.sim.simulate import SimConfig, simulate_sequence

    out = tmp_path_factory.mktemp("sim")
    config = SimConfig(
        seconds=7.3, lidar="vlp16", formats=["ros1", "mcap", "sqlite"], map_resolution=0.1
    )
    simulate_sequence(config, out)
    return out, json.loads((out / "metadata.json").read_text())


def test_info_matches_metadata(sequence):
    out, meta = sequence
    for fmt in ("ros1", "mcap", "sqlite"):
        with SequenceReader(out / meta["files"][f"bag_{fmt}"]) as reader:
            info = reader.info()
        assert info.lidar_topic == meta["topics"]["lidar"]
        assert info.imu_topic == meta["topics"]["imu"]
        assert (info.scan_count, info.imu_count) == (meta["num_scans"], meta["num_imu"])
        rates = {t.name: t.rate_hz for t in info.topics}
        assert rates[info.lidar_topic] == pytest.approx(meta["scan_rate"], rel=1e-6)
        assert rates[info.imu_topic] == pytest.approx(meta["imu_rate"], rel=1e-6)
        fields = [(f["name"], f["offset"]) for f in info.point_fields]
        assert fields == [(f[0], f[1]) for f in meta["lidar"]["point_fields"]]
        tf = meta["lidar"]["time_field"]
        assert info.time_convention == f"{tf['name']}: {tf['reference']} {tf['unit']}"
        assert info.start == pytest.approx(meta["start_stamp"], abs=1e-6)


def test_scans_identical_across_formats_and_stamped_like_gt(sequence):
    out, meta = sequence
    gt_stamps = np.loadtxt(out / meta["files"]["gt_scans"])[:, 0]
    readers = [SequenceReader(out / meta["files"][f"bag_{f}"]) for f in ("ros1", "mcap", "sqlite")]
    points = 0
    try:
        for k, (a, b, c) in enumerate(zip(*(r.scans() for r in readers), strict=True)):
            assert a.stamp == pytest.approx(gt_stamps[k], abs=1e-6)
            for other in (b, c):
                np.testing.assert_array_equal(a.points, other.points)
                np.testing.assert_array_equal(a.times, other.times)
            assert a.times.min() >= 0 and a.times.max() < 0.1
            points += len(a)
    finally:
        for reader in readers:
            reader.close()
    assert k + 1 == meta["num_scans"] and points == meta["num_points"]


def test_imu_stamps_match_gt(sequence):
    out, meta = sequence
    gt_t = np.loadtxt(out / meta["files"]["gt_imu"])[:, 0]
    with SequenceReader(out / meta["files"]["bag_mcap"]) as reader:
        imu = reader.imu()
    # correctly rounded seconds: equal to the GT file's "%d.%09d" stamps, bit for bit
    np.testing.assert_array_equal(imu.t, gt_t)
    gt_scans = np.loadtxt(out / meta["files"]["gt_scans"])[:, 0]
    with SequenceReader(out / meta["files"]["bag_ros1"]) as reader:
        scan_stamps = np.array([s.stamp for s in reader.scans()])
    np.testing.assert_array_equal(scan_stamps, gt_scans)
    assert np.isin(scan_stamps, imu.t).all()  # every sweep starts at an IMU sample
    still = imu.t < meta["stationary_intervals"][0][1] - 0.5
    assert np.linalg.norm(imu.acc[still].mean(axis=0)) == pytest.approx(
        meta["gravity"][2] * -1, abs=0.05
    )


def test_maps_load_the_same(sequence):
    out, meta = sequence
    pcd = load_map(out / meta["files"]["map_pcd"])
    ply = load_map(out / meta["files"]["map_ply"])
    assert pcd.info.count == ply.info.count == meta["map"]["points"]
    np.testing.assert_array_equal(pcd.points, ply.points)
