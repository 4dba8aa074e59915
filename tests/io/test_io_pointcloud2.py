"""PointCloud2 layout conversion and decoding, on real rosbags message objects."""

from __future__ import annotations

import logging

import numpy as np
import pytest
from rosbags.typesys import Stores, get_typestore

from helpers.bags import FUSIONPORTABLE
from paloc.errors import InputFileError
from paloc.io.pointcloud2 import (
    decode_pointcloud2,
    dtype_to_fields,
    fields_to_dtype,
    time_convention,
)
from paloc.sim.point_layouts import LAYOUTS, pointfields

TYPES = get_typestore(Stores.ROS2_HUMBLE).types
STAMP_NS = 1_700_000_123_456_789_012


def make_msg(cloud: np.ndarray, stamp_ns: int = STAMP_NS, row_pad: int = 0):
    """A sensor_msgs/PointCloud2 message object, optionally with padding after each row."""
    fields, step, big = dtype_to_fields(cloud.dtype)
    cloud2d = cloud.reshape(1, -1) if cloud.ndim == 1 else cloud
    height, width = cloud2d.shape
    rows = np.ascontiguousarray(cloud2d).view(np.uint8).reshape(height, width * step)
    data = np.concatenate([rows, np.zeros((height, row_pad), np.uint8)], axis=1).reshape(-1)
    pf = TYPES["sensor_msgs/msg/PointField"]
    return TYPES["sensor_msgs/msg/PointCloud2"](
        header=TYPES["std_msgs/msg/Header"](
            stamp=TYPES["builtin_interfaces/msg/Time"](
                sec=stamp_ns // 10**9, nanosec=stamp_ns % 10**9
            ),
            frame_id="lidar",
        ),
        height=height,
        width=width,
        fields=[
            pf(name=f.name, offset=f.offset, datatype=f.datatype, count=f.count) for f in fields
        ],
        is_bigendian=big,
        point_step=step,
        row_step=width * step + row_pad,
        data=data,
        is_dense=False,
    )


def xyz_cloud(dtype, n: int, seed: int = 0) -> np.ndarray:
    rng = np.random.default_rng(seed)
    cloud = np.zeros(n, dtype=dtype)
    for k in "xyz":
        cloud[k] = rng.uniform(-30, 30, n)
    return cloud


@pytest.mark.parametrize("layout", sorted(LAYOUTS))
def test_fields_match_driver_layouts_both_ways(layout):
    dtype = LAYOUTS[layout]
    fields, step, big = dtype_to_fields(dtype)
    assert [tuple(f) for f in fields] == pointfields(dtype)
    assert step == dtype.itemsize and not big
    assert fields_to_dtype(fields, step, big) == dtype


def test_big_endian_and_count_fields_round_trip():
    dtype = np.dtype(
        {
            "names": ["x", "y", "z", "rgb"],
            "formats": [">f4", ">f4", ">f4", (">u1", 3)],
            "offsets": [0, 4, 8, 12],
            "itemsize": 16,
        }
    )
    fields, step, big = dtype_to_fields(dtype)
    assert big and step == 16 and fields[3].count == 3 and fields[3].datatype == 2
    assert fields_to_dtype(fields, step, big) == dtype
    cloud = xyz_cloud(dtype, 50)
    scan = decode_pointcloud2(make_msg(cloud))
    np.testing.assert_array_equal(scan.points, np.stack([cloud[k] for k in "xyz"], 1))
    assert scan.points.dtype.byteorder in "=<|"


def test_nan_and_inf_points_are_dropped_and_counted():
    cloud = xyz_cloud(LAYOUTS["velodyne"], 100)
    cloud["time"] = np.linspace(0, 0.099, 100)
    cloud["x"][[3, 10]] = np.nan
    cloud["z"][50] = np.inf
    scan = decode_pointcloud2(make_msg(cloud))
    assert scan.dropped == 3 and len(scan) == 97
    keep = np.setdiff1d(np.arange(100), [3, 10, 50])
    np.testing.assert_array_equal(scan.points[:, 1], cloud["y"][keep])
    np.testing.assert_allclose(scan.times, cloud["time"][keep].astype(np.float64))
    assert np.isfinite(scan.points).all()


def test_row_step_padding_is_honoured():
    cloud = xyz_cloud(LAYOUTS["ouster"], 4 * 32).reshape(4, 32)
    cloud["t"] = np.arange(32, dtype=np.uint32) * 1000
    scan = decode_pointcloud2(make_msg(cloud, row_pad=7))
    np.testing.assert_array_equal(scan.points[:, 0], cloud["x"].ravel())
    np.testing.assert_allclose(scan.times, np.tile(np.arange(32) * 1e-6, 4))


@pytest.mark.parametrize(
    ("values", "unit", "reference"),
    [
        (STAMP_NS * 1e-9 + np.linspace(0, 0.1, 20), "s", "absolute"),
        (STAMP_NS + np.linspace(0, 1e8, 20), "ns", "absolute"),
        (np.linspace(0, 0.1, 20), "s", "relative"),
        (np.linspace(0, 1e8, 20), "ns", "relative"),
    ],
)
def test_float64_time_units_detected_by_magnitude(values, unit, reference):
    dtype = np.dtype(
        {
            "names": ["x", "y", "z", "timestamp"],
            "formats": ["<f4"] * 3 + ["<f8"],
            "offsets": [0, 4, 8, 12],
            "itemsize": 20,
        }
    )
    cloud = xyz_cloud(dtype, 20)
    cloud["timestamp"] = values
    conv = time_convention(dtype, cloud["timestamp"], STAMP_NS * 1e-9)
    assert (conv.unit, conv.reference) == (unit, reference)
    scan = decode_pointcloud2(make_msg(cloud))
    np.testing.assert_allclose(scan.times, np.linspace(0, 0.1, 20), atol=1e-6)
    assert scan.time_field == "timestamp"


def test_no_time_field_unorganized_times_follow_clockwise_azimuth(caplog):
    dtype = np.dtype({"names": ["x", "y", "z", "intensity"], "formats": ["<f4"] * 4})
    n, period = 360, 0.1
    t_true = np.arange(n) / n * period
    az = 0.7 - 2 * np.pi * t_true / period  # clockwise from 0.7 rad
    cloud = np.zeros(n, dtype=dtype)
    cloud["x"], cloud["y"], cloud["z"] = 10 * np.cos(az), 10 * np.sin(az), 1.0
    cloud = np.concatenate([np.zeros(2, dtype), cloud])  # leading (0, 0, 0) non-returns
    with caplog.at_level(logging.WARNING):
        scan = decode_pointcloud2(make_msg(cloud), sweep_period=period, source="/velodyne_points")
    assert scan.time_field is None
    assert scan.dropped == scan.dropped_zero == 2  # non-returns dropped, azimuth from the rest
    assert any(
        "no per-point time" in r.message and "/velodyne_points" in r.message for r in caplog.records
    )
    np.testing.assert_allclose(scan.times, t_true, atol=1e-6)


def test_no_time_field_organized_times_by_column(caplog):
    dtype = np.dtype({"names": ["x", "y", "z"], "formats": ["<f4"] * 3})
    cloud = xyz_cloud(dtype, 8 * 50).reshape(8, 50)
    cloud["x"][2, 5] = np.nan
    with caplog.at_level(logging.WARNING):
        scan = decode_pointcloud2(make_msg(cloud))
    expected = np.delete(np.tile(np.arange(50) / 50 * 0.1, 8), 2 * 50 + 5)
    np.testing.assert_allclose(scan.times, expected)
    assert scan.dropped == 1 and scan.time_field is None
    assert caplog.records


def test_livox_line_is_the_ring_and_intensity_is_kept():
    cloud = xyz_cloud(LAYOUTS["livox"], 30)
    cloud["line"] = np.arange(30) % 6
    cloud["intensity"] = np.arange(30)
    cloud["offset_time"] = np.arange(30) * 3_000_000
    scan = decode_pointcloud2(make_msg(cloud))
    np.testing.assert_array_equal(scan.ring, np.arange(30) % 6)
    np.testing.assert_array_equal(scan.intensity, np.arange(30, dtype=np.float32))
    np.testing.assert_allclose(scan.times, np.arange(30) * 3e-3)
    assert scan.stamp == pytest.approx(STAMP_NS * 1e-9, abs=1e-6)


def test_field_outside_point_step_is_an_input_error():
    msg = make_msg(xyz_cloud(LAYOUTS["velodyne"], 10))
    msg.point_step = 16
    with pytest.raises(InputFileError, match="outside point_step"):
        decode_pointcloud2(msg, source="/cloud")


def test_short_data_is_an_input_error():
    msg = make_msg(xyz_cloud(LAYOUTS["velodyne"], 10))
    msg.data = msg.data[:100]
    with pytest.raises(InputFileError, match="bytes"):
        decode_pointcloud2(msg, source="/cloud")


def test_decode_views_message_data_without_copy_of_the_cloud():
    cloud = xyz_cloud(LAYOUTS["ouster"], 1000)
    msg = make_msg(cloud)
    from paloc.io.pointcloud2 import cloud_view

    view = cloud_view(msg)
    assert np.shares_memory(view, msg.data)


def test_constant_time_field_is_treated_as_missing(caplog):
    """PALoc synthesises (i mod 2048) / 20480 s for these bags; column-uniform times agree."""
    cloud = xyz_cloud(FUSIONPORTABLE, 4 * 2048).reshape(4, 2048)
    with caplog.at_level(logging.WARNING):
        scan = decode_pointcloud2(make_msg(cloud), source="/os_cloud_node/points")
    assert scan.time_field is None
    np.testing.assert_allclose(scan.times, (np.arange(4 * 2048) % 2048) / 20480, atol=1e-12)
    assert any("'time' is constant" in r.message for r in caplog.records)


def test_single_point_cloud_keeps_its_time():
    cloud = xyz_cloud(LAYOUTS["velodyne"], 1)
    cloud["time"] = 0.05
    scan = decode_pointcloud2(make_msg(cloud))
    assert scan.time_field == "time" and scan.times.tolist() == [pytest.approx(0.05)]


def test_organised_ouster_cloud_drops_and_counts_nan_and_zero_returns():
    """ouster-ros writes (0, 0, 0) for a missing return, other drivers NaN: both are dropped."""
    cloud = xyz_cloud(LAYOUTS["ouster"], 16 * 64).reshape(16, 64)
    cloud["t"] = np.tile(np.arange(64) * 1_562_500, (16, 1))
    rng = np.random.default_rng(3)
    zero = rng.random((16, 64)) < 0.2
    nan = ~zero & (rng.random((16, 64)) < 0.1)
    for axis in "xyz":
        cloud[axis][zero] = 0.0
    cloud["y"][nan] = np.nan
    scan = decode_pointcloud2(make_msg(cloud))
    keep = ~(zero | nan)
    assert scan.dropped_zero == int(zero.sum()) > 0
    assert scan.dropped == int(zero.sum() + nan.sum())
    np.testing.assert_array_equal(scan.points[:, 0], cloud["x"][keep])
    np.testing.assert_allclose(scan.times, cloud["t"][keep] * 1e-9)
    assert not np.any(np.all(scan.points == 0, axis=1))
