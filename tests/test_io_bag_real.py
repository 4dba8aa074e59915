"""Bags as other recorders write them: compressed MCAP chunks (mcap library), split ROS2 bags,
Livox CustomMsg, ROS1 bags with chunks past 4 GiB, g-unit IMUs, /tf_static extrinsics, clock
jumps, dropped messages and a LiDAR/IMU time offset."""

from __future__ import annotations

import numpy as np
import pytest
from test_io_bag import PERIOD, T0_NS, sweep

from paloc.io.bag_reader import SequenceReader
from paloc.io.bag_variants import McapChunkWriter, join_split_ros2
from paloc.io.bag_writer import BagWriter

PC2 = "sensor_msgs/msg/PointCloud2"


def pointcloud_msg(store, cloud: np.ndarray, stamp_ns: int, frame: str = "lidar"):
    """A ROS2 PointCloud2 of a structured array, as drivers publish it."""
    from paloc.io.pointcloud2 import dtype_to_fields

    fields, step, big = dtype_to_fields(cloud.dtype)
    types = store.types
    height, width = (1, cloud.shape[0]) if cloud.ndim == 1 else cloud.shape
    return types[PC2](
        header=types["std_msgs/msg/Header"](
            stamp=types["builtin_interfaces/msg/Time"](
                sec=stamp_ns // 1_000_000_000, nanosec=stamp_ns % 1_000_000_000
            ),
            frame_id=frame,
        ),
        height=height,
        width=width,
        fields=[
            types["sensor_msgs/msg/PointField"](
                name=f.name, offset=f.offset, datatype=f.datatype, count=f.count
            )
            for f in fields
        ],
        is_bigendian=big,
        point_step=step,
        row_step=step * width,
        data=np.ascontiguousarray(cloud).reshape(-1).view(np.uint8),
        is_dense=False,
    )


def assert_scans_match(scans, truth):
    assert len(scans) == len(truth)
    for scan, (_, stamp_ns, xyz, t_rel) in zip(scans, truth, strict=True):
        finite = np.isfinite(xyz).all(axis=1)
        assert scan.stamp == pytest.approx(stamp_ns * 1e-9, abs=1e-6)
        np.testing.assert_array_equal(scan.points, xyz[finite].astype(np.float32))
        np.testing.assert_allclose(scan.times, t_rel[finite], atol=1e-6, rtol=0)


@pytest.mark.parametrize("compression", ["zstd", "lz4"])
def test_mcap_written_by_the_mcap_library_with_compressed_chunks(tmp_path, compression):
    """Small chunks so that each holds a few messages and every chunk is decompressed."""
    from mcap.reader import make_reader

    truth = [sweep("ouster", i) for i in range(4)]
    path = tmp_path / f"rec_{compression}.mcap"
    with McapChunkWriter(path, compression, chunk_size=64 * 1024) as writer:
        for cloud, stamp_ns, _, _ in truth:
            writer.write(
                "/os/points", PC2, stamp_ns, pointcloud_msg(writer.typestore, cloud, stamp_ns)
            )
    with path.open("rb") as f:
        chunks = {c.compression for c in make_reader(f).get_summary().chunk_indexes}
    assert chunks == {compression}
    with SequenceReader(path) as reader:
        info = reader.info()
        scans = list(reader.scans())
    assert info.format == "mcap" and info.scan_count == 4
    assert_scans_match(scans, truth)


def test_split_ros2_bag_reads_as_one_sequence(tmp_path):
    """Three files, as `ros2 bag record --max-bag-duration` leaves them, IMU across the splits."""
    truth = [sweep("ouster", i) for i in range(6)]
    imu_ns = T0_NS + np.arange(120) * 5_000_000
    acc, gyr = np.random.default_rng(4).normal(size=(2, 120, 3))
    parts = []
    for part, (lo, hi) in enumerate([(0, 2), (2, 4), (4, 6)]):
        parts.append(tmp_path / f"part{part}")
        with BagWriter(parts[-1], "mcap", compression="zstd") as writer:
            for cloud, stamp_ns, _, _ in truth[lo:hi]:
                writer.write_pointcloud2("/points", stamp_ns, "lidar", cloud)
            s = slice(lo * 20, hi * 20)
            writer.write_imu_batch("/imu", imu_ns[s], "imu", acc[s], gyr[s])
    bag = join_split_ros2(parts, tmp_path / "rec")
    assert sorted(p.name for p in bag.iterdir()) == [
        "metadata.yaml",
        "rec_0.mcap",
        "rec_1.mcap",
        "rec_2.mcap",
    ]
    with SequenceReader(bag) as reader:
        info = reader.info()
        scans = list(reader.scans())
        imu = reader.imu()
    assert info.format == "ros2-dir" and (info.scan_count, info.imu_count) == (6, 120)
    assert_scans_match(scans, truth)
    np.testing.assert_array_equal(imu.acc, acc)
    assert np.all(np.diff(imu.t) > 0)


# -- Livox CustomMsg ---------------------------------------------------------------------------
def livox_sweep(index: int, n: int = 1500, seed: int = 0):
    """(xyz (n, 3) float32, offset_time ns, reflectivity, line) of a non-repetitive Livox sweep,
    some points missing: (0, 0, 0) as the driver writes them."""
    rng = np.random.default_rng(seed + index)
    xyz = rng.uniform([2, -10, -2], [40, 10, 5], (n, 3)).astype(np.float32)
    xyz[rng.random(n) < 0.05] = 0.0
    offset = np.sort(rng.integers(0, 100_000_000, n)).astype(np.uint32)
    return (
        xyz,
        offset,
        rng.integers(0, 256, n).astype(np.uint8),
        (np.arange(n) % 4).astype(np.uint8),
    )


def livox_msg(store, package: str, stamp_ns: int, timebase: int, sweep_data, header):
    xyz, offset, refl, line = sweep_data
    types = store.types
    point = types[f"{package}/msg/CustomPoint"]
    points = [
        point(
            offset_time=int(o),
            x=float(p[0]),
            y=float(p[1]),
            z=float(p[2]),
            reflectivity=int(r),
            tag=16,
            line=int(ln),
        )
        for p, o, r, ln in zip(xyz, offset, refl, line, strict=True)
    ]
    return types[f"{package}/msg/CustomMsg"](
        header=header,
        timebase=timebase,
        point_num=len(points),
        lidar_id=0,
        rsvd=np.zeros(3, np.uint8),
        points=points,
    )


@pytest.mark.parametrize(
    ("package", "fmt", "compression"),
    [
        ("livox_ros_driver", "ros1", "lz4"),
        ("livox_ros_driver", "ros1", None),
        ("livox_ros_driver2", "mcap", "zstd"),
        ("livox_ros_driver2", "sqlite", None),
        ("livox_ros_driver2", "mcap-chunks", "lz4"),
    ],
)
def test_livox_custom_msg_bags(tmp_path, package, fmt, compression, monkeypatch):
    msgtype = f"{package}/msg/CustomMsg"
    sweeps = [livox_sweep(i) for i in range(3)]
    stamps = [T0_NS + i * int(PERIOD * 1e9) for i in range(3)]
    # livox_ros_driver2 stamps the header with the timebase; some setups stamp it later
    timebases = [s - 2_000_000 for s in stamps]
    if fmt == "mcap-chunks":
        path = tmp_path / "livox.mcap"
        with McapChunkWriter(path, compression, chunk_size=16 * 1024) as writer:
            for stamp, tb, data in zip(stamps, timebases, sweeps, strict=True):
                header = writer.typestore.types["std_msgs/msg/Header"](
                    stamp=writer.typestore.types["builtin_interfaces/msg/Time"](
                        sec=stamp // 10**9, nanosec=stamp % 10**9
                    ),
                    frame_id="livox_frame",
                )
                writer.write(
                    "/livox/lidar",
                    msgtype,
                    stamp,
                    livox_msg(writer.typestore, package, stamp, tb, data, header),
                )
    else:
        path = tmp_path / ("livox.bag" if fmt == "ros1" else "livox")
        with BagWriter(path, fmt, compression=compression) as writer:
            for stamp, tb, data in zip(stamps, timebases, sweeps, strict=True):
                header = writer.header(stamp, "livox_frame", "/livox/lidar")
                msg = livox_msg(writer.typestore, package, stamp, tb, data, header)
                writer.write("/livox/lidar", msgtype, stamp, msg)
    import paloc.io.bag_reader as bag_reader

    slow = []
    reference = bag_reader.points_of_message
    monkeypatch.setattr(
        bag_reader, "points_of_message", lambda msg: slow.append(1) or reference(msg)
    )
    with SequenceReader(path) as reader:
        info = reader.info()
        slow.clear()
        scans = list(reader.scans())
    assert len(slow) == 1  # only the first message is deserialized, to check the byte layout
    assert info.lidar_topic == "/livox/lidar" and info.time_field == "offset_time"
    assert info.points_per_scan == 1500 and info.frame_id == "livox_frame"
    assert [f["name"] for f in info.point_fields][:4] == ["offset_time", "x", "y", "z"]
    for scan, stamp, tb, (xyz, offset, refl, line) in zip(
        scans, stamps, timebases, sweeps, strict=True
    ):
        keep = np.any(xyz != 0, axis=1)
        assert scan.dropped == scan.dropped_zero == int((~keep).sum()) > 0
        assert scan.stamp == pytest.approx(stamp * 1e-9, abs=1e-6)
        np.testing.assert_array_equal(scan.points, xyz[keep])
        np.testing.assert_allclose(
            scan.times, (offset[keep].astype(np.int64) + (tb - stamp)) * 1e-9, atol=1e-12
        )
        np.testing.assert_array_equal(scan.ring, line[keep])
        np.testing.assert_array_equal(scan.intensity, refl[keep].astype(np.float32))
        assert scan.time_field == "offset_time"


def test_livox_offset_times_deskew_the_sweep(tmp_path):
    """A sensor turning at 1 rad/s: deskewing with the CustomMsg's offset times (read from a
    bag) brings every point back to where the sensor at the sweep start would see it."""
    from scipy.spatial.transform import Rotation

    from paloc.engine.deskew import deskew

    rng = np.random.default_rng(1)
    world = rng.uniform([5, -5, -1], [20, 5, 3], (1500, 3))
    xyz, offset, refl, line = livox_sweep(0)
    t = offset * 1e-9
    # the sensor at time t is yawed by w t: it sees R(t)^T p
    seen = np.einsum("nji,nj->ni", Rotation.from_euler("z", t[:, None]).as_matrix(), world)
    path = tmp_path / "turning.bag"
    with BagWriter(path) as writer:
        header = writer.header(T0_NS, "livox_frame", "/livox/lidar")
        data = (seen.astype(np.float32), offset, refl, line)
        msg = livox_msg(writer.typestore, "livox_ros_driver", T0_NS, T0_NS, data, header)
        writer.write("/livox/lidar", "livox_ros_driver/msg/CustomMsg", T0_NS, msg)
    with SequenceReader(path) as reader:
        (scan,) = reader.scans()
    omega = np.array([0.0, 0.0, 1.0])
    fixed = deskew(scan.points, scan.times, scan.stamp, np.eye(4), np.zeros(3), omega)
    skewed = deskew(scan.points, np.zeros(len(scan)), scan.stamp, np.eye(4), np.zeros(3), omega)
    assert np.abs(fixed - world).max() < 1e-4
    assert np.abs(skewed - world).max() > 0.5  # the sweep's 0.1 rad would be left in
