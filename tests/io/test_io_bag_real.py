"""Bags as other recorders write them: compressed MCAP chunks (mcap library), split ROS2 bags,
Livox CustomMsg, ROS1 bags with chunks past 4 GiB, g-unit IMUs, /tf_static extrinsics, clock
jumps, dropped messages and a LiDAR/IMU time offset."""

from __future__ import annotations

import numpy as np
import pytest

from helpers.bag_variants import McapChunkWriter, join_split_ros2
from helpers.bags import PERIOD, T0_NS, sweep
from paloc.io.bag_reader import SequenceReader
from paloc.io.bag_writer import BagWriter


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
            writer.write_pointcloud2("/os/points", stamp_ns, "lidar", cloud)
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


# -- IMU units ---------------------------------------------------------------------------------
def imu_bag(path, acc, gyr, rate=200, fmt="ros1"):
    stamps = T0_NS + np.arange(len(acc)) * (1_000_000_000 // rate)
    with BagWriter(path, fmt) as writer:
        writer.write_imu_batch("/imu", stamps, "imu", acc, gyr)
    return stamps


@pytest.mark.parametrize("still", [True, False])
def test_imu_in_g_is_detected_and_converted(tmp_path, still):
    """Livox-style IMU in g: still (norm 1 g) or moving (no still sample: all samples used)."""
    from paloc.io.imu_units import G

    rng = np.random.default_rng(2)
    n = 400
    acc_g = rng.normal(0, 0.01 if still else 0.2, (n, 3)) + [0.02, -0.03, 1.0]
    gyr = rng.normal(0, 0.002 if still else 0.8, (n, 3))
    imu_bag(tmp_path / "g.bag", acc_g, gyr)
    with SequenceReader(tmp_path / "g.bag", require_lidar=False) as reader:
        imu = reader.imu()
        unit = reader.acc_unit
    assert unit.unit == "g" and unit.still is still and unit.scale == G
    np.testing.assert_allclose(imu.acc, acc_g * G)
    assert "converted" in unit.label
    with SequenceReader(tmp_path / "g.bag", require_lidar=False, acc_unit="m/s^2") as reader:
        np.testing.assert_array_equal(reader.imu().acc, acc_g)  # config wins
        assert reader.acc_unit.source == "config"


def test_imu_in_m_s2_is_left_alone_and_nonsense_is_reported(tmp_path):
    rng = np.random.default_rng(3)
    acc = rng.normal(0, 0.05, (300, 3)) + [0.1, 0.2, 9.79]
    gyr = rng.normal(0, 0.001, (300, 3))
    imu_bag(tmp_path / "ms2.bag", acc, gyr)
    imu_bag(tmp_path / "odd.bag", acc * 0.3, gyr)  # ~2.9: neither
    with SequenceReader(tmp_path / "ms2.bag", require_lidar=False) as reader:
        np.testing.assert_array_equal(reader.imu().acc, acc)
        assert reader.acc_unit.unit == "m/s^2"
    with SequenceReader(tmp_path / "odd.bag", require_lidar=False) as reader:
        reader.imu()
        assert reader.acc_unit.unit == "unknown" and "neither" in reader.acc_unit.label


# -- /tf_static extrinsic ------------------------------------------------------------------------
# as the Ouster driver publishes them (OS1 sensor frame: lidar yawed 180 deg, 36.18 mm up)
OS_LIDAR = ((0.0, 0.0, 0.03618), (0.0, 0.0, 1.0, 0.0))
OS_IMU = ((0.006253, -0.011775, 0.007645), (0.0, 0.0, 0.0, 1.0))


def tf(parent, child, xyz, quat, stamp_ns=T0_NS):
    return {
        "header": {"stamp": stamp_ns, "frame_id": parent},
        "child_frame_id": child,
        "transform": {
            "translation": dict(zip("xyz", xyz, strict=True)),
            "rotation": dict(zip("xyzw", quat, strict=True)),
        },
    }


def matrix(xyz, quat):
    from scipy.spatial.transform import Rotation

    T = np.eye(4)
    T[:3, :3] = Rotation.from_quat(quat).as_matrix()
    T[:3, 3] = xyz
    return T


def ouster_bag(path, fmt, with_tf=True, slash=False):
    """/os_cloud_node/points in os_lidar, /os_cloud_node/imu in os_imu, extrinsic in /tf_static."""
    with BagWriter(path, fmt) as writer:
        if with_tf:
            pre = "/" if slash else ""
            msg = {
                "transforms": [
                    tf(pre + "os_sensor", pre + "os_lidar", *OS_LIDAR),
                    tf(pre + "os_sensor", pre + "os_imu", *OS_IMU),
                ]
            }
            writer.write("/tf_static", "tf2_msgs/msg/TFMessage", T0_NS, msg)
        for i in range(3):
            cloud, stamp_ns, _, _ = sweep("ouster", i)
            writer.write_pointcloud2("/os_cloud_node/points", stamp_ns, "os_lidar", cloud)
        stamps = T0_NS + np.arange(60) * 5_000_000
        acc = np.tile([0.0, 0.0, 9.81], (60, 1))
        writer.write_imu_batch("/os_cloud_node/imu", stamps, "os_imu", acc, np.zeros((60, 3)))


@pytest.mark.parametrize(("fmt", "slash"), [("ros1", True), ("sqlite", False), ("mcap", False)])
def test_extrinsic_from_tf_static_composes_imu_to_lidar(tmp_path, fmt, slash):
    from paloc.engine.config import EngineConfig
    from paloc.engine.inputs import extrinsic

    path = tmp_path / ("os.bag" if fmt == "ros1" else "os")
    ouster_bag(path, fmt, slash=slash)
    expected = np.linalg.inv(matrix(*OS_IMU)) @ matrix(*OS_LIDAR)
    with SequenceReader(path) as reader:
        found = reader.extrinsic_from_tf()
        T, source = extrinsic(EngineConfig(), path, reader)
        given = np.eye(4)
        given[:3, 3] = [0.1, 0.0, 0.0]
        cfg = EngineConfig.model_validate({"input": {"T_imu_lidar": given.tolist()}})
        T_cfg, source_cfg = extrinsic(cfg, path, reader)
        info = reader.checks(reader.info())
    assert found.path == ["os_imu", "os_sensor", "os_lidar"]
    np.testing.assert_allclose(T, expected, atol=1e-12)
    np.testing.assert_allclose(T[:3, :3], np.diag([-1.0, -1.0, 1.0]), atol=1e-12)
    np.testing.assert_allclose(T[:3, 3], [-0.006253, 0.011775, 0.03618 - 0.007645], atol=1e-12)
    assert source == "/tf_static (os_imu <- os_sensor <- os_lidar)"
    assert source_cfg == "config" and np.array_equal(T_cfg, given)  # the config wins
    assert info.extrinsic["source"] == "/tf_static (os_imu <- os_sensor <- os_lidar)"
    assert info.imu_frame == "os_imu" and info.frame_id == "os_lidar"


def test_extrinsic_source_goes_into_the_run_summary(tmp_path):
    """open_inputs -> Inputs.summary() is run.json["input"]."""
    import open3d as o3d

    from paloc.engine.config import EngineConfig
    from paloc.engine.inputs import open_inputs

    ouster_bag(tmp_path / "os.bag", "ros1")
    ouster_bag(tmp_path / "plain.bag", "ros1", with_tf=False)
    pts = np.random.default_rng(0).uniform(-20, 20, (5000, 3))
    o3d.t.io.write_point_cloud(
        str(tmp_path / "map.pcd"), o3d.t.geometry.PointCloud(o3d.core.Tensor(pts))
    )
    cfg = EngineConfig.model_validate({"input": {"imu_time_offset": 0.02}})
    with open_inputs(tmp_path / "os.bag", tmp_path / "map.pcd", cfg) as inputs:
        summary = inputs.summary()
        imu_t0 = inputs.imu.t[0]
    with open_inputs(tmp_path / "plain.bag", tmp_path / "map.pcd", EngineConfig()) as inputs:
        plain = inputs.summary()
    assert summary["T_imu_lidar_source"] == "/tf_static (os_imu <- os_sensor <- os_lidar)"
    assert summary["T_imu_lidar"][0][0] == pytest.approx(-1.0)
    assert summary["imu_acc_unit"].startswith("m/s^2 (detected")
    assert summary["imu_time_offset_s"] == 0.02
    assert imu_t0 == pytest.approx(T0_NS * 1e-9 - 0.02, abs=1e-6)
    assert plain["T_imu_lidar_source"] == "identity (none given)"


# -- clock jumps, dropped and repeated messages ------------------------------------------------
def test_clock_jumps_and_dropped_messages_are_reported_not_fatal(tmp_path):
    path = tmp_path / "jumpy.bag"
    stamps = [T0_NS + i * 100_000_000 for i in range(12)]
    del stamps[5:7]  # two scans dropped
    stamps.insert(8, stamps[7] - 500_000_000)  # clock steps back 0.5 s for one scan
    imu_ns = T0_NS + np.arange(300) * 5_000_000
    imu_ns = np.delete(imu_ns, np.arange(100, 110))  # 10 IMU messages dropped
    imu_ns[200:] += 3_000_000_000  # IMU clock steps forward 3 s
    imu_ns = np.insert(imu_ns, 50, imu_ns[50])  # a repeated stamp
    n = len(imu_ns)
    with BagWriter(path) as writer:
        for i, stamp in enumerate(stamps):  # recorded on arrival, in order, whatever the stamp
            arrival = T0_NS + i * 100_000_000 + 120_000_000
            cloud = sweep("velodyne", i)[0]
            writer.write_pointcloud2("/points", stamp, "lidar", cloud, record_ns=arrival)
        acc = np.tile([0.0, 0.0, 9.81], (n, 1))
        writer.write_imu_batch("/imu", imu_ns, "imu", acc, np.zeros((n, 3)))
    with SequenceReader(path) as reader:
        info = reader.checks(reader.info())
        scans = [s.stamp for s in reader.scans()]
        imu = reader.imu()
        skipped = reader.skipped_scans
    lidar, imu_h = info.lidar_health, info.imu_health
    assert lidar["period"] == pytest.approx(0.1) and lidar["messages"] == 11
    assert lidar["dropped"] == 2 and lidar["gaps"] == 1
    assert lidar["jumps_backward"] == 1
    assert skipped == 1 and len(scans) == 10 and np.all(np.diff(scans) > 0)
    assert imu_h["dropped"] == 10 and imu_h["jumps_forward"] == 1 and imu_h["repeated"] == 1
    assert len(imu) == n - 1 and np.all(np.diff(imu.t) > 0)


# -- compression and files, as inspect reports them ---------------------------------------------
def test_storage_reports_compression_and_files(tmp_path):
    cloud, stamp_ns, _, _ = sweep("ouster", 0)
    found = {}
    for name, fmt, comp in [
        ("plain.bag", "ros1", None),
        ("lz4.bag", "ros1", "lz4"),
        ("bz2.bag", "ros1", "bz2"),
        ("zstd_msg", "mcap", "zstd"),
        ("plain_db", "sqlite", None),
    ]:
        with BagWriter(tmp_path / name, fmt, compression=comp) as writer:
            writer.write_pointcloud2("/points", stamp_ns, "lidar", cloud)
        with SequenceReader(tmp_path / name) as reader:
            found[name] = reader.info().storage
    with McapChunkWriter(tmp_path / "chunks.mcap", "lz4") as writer:
        writer.write_pointcloud2("/points", stamp_ns, "lidar", cloud)
    with SequenceReader(tmp_path / "chunks.mcap") as reader:
        found["chunks.mcap"] = reader.info().storage
    assert found["plain.bag"] == {"files": ["plain.bag"], "compression": ["none"]}
    assert found["lz4.bag"]["compression"] == ["lz4"]
    assert found["bz2.bag"]["compression"] == ["bz2"]
    assert "zstd per message" in found["zstd_msg"]["compression"]
    assert found["zstd_msg"]["files"] == ["zstd_msg.mcap"]
    assert found["plain_db"] == {"files": ["plain_db.db3"], "compression": ["none"]}
    assert found["chunks.mcap"] == {"files": ["chunks.mcap"], "compression": ["lz4"]}


# -- ROS1 bags over 4 GiB ----------------------------------------------------------------------
HOLE = 4_400_000_000  # bytes: every chunk and the index end up past 2**32


def _records(data: bytes, pos: int):
    """(start, header start, header bytes, op) of each ROS1 record from ``pos``."""
    import struct

    while pos < len(data):
        (hlen,) = struct.unpack_from("<I", data, pos)
        header = data[pos + 4 : pos + 4 + hlen]
        (dlen,) = struct.unpack_from("<I", data, pos + 4 + hlen)
        fields, at = {}, 0
        while at < hlen:
            (flen,) = struct.unpack_from("<I", header, at)
            name, _, value = header[at + 4 : at + 4 + flen].partition(b"=")
            fields[name] = (pos + 4 + at + 4 + len(name) + 1, value)
            at += 4 + flen
        yield pos, fields
        pos += 4 + hlen + 4 + dlen


def shift_past_4gib(src, dst) -> None:
    """Rewrite a rosbags-written ROS1 bag with a sparse hole of HOLE bytes after its header
    record: the same bag, with chunk positions and index position above 4 GiB (uint64 fields
    in the format), costing no disk space."""
    import struct

    data = bytearray(src.read_bytes())
    records = list(_records(bytes(data), 13))
    for _, fields in records:
        for key in (b"index_pos", b"chunk_pos"):
            if key in fields:
                at, value = fields[key]
                struct.pack_into("<Q", data, at, struct.unpack("<Q", value)[0] + HOLE)
    first_end = records[1][0]  # the bag header record (4096 bytes padded) ends here
    with dst.open("wb") as f:
        f.write(data[:first_end])
        f.seek(HOLE, 1)
        f.write(data[first_end:])


@pytest.mark.parametrize("compression", [None, "lz4"])
def test_ros1_bag_with_chunks_past_4_gib(tmp_path, compression):
    from paloc.io.ros1_direct import ros1_direct_messages

    small = tmp_path / "small.bag"
    truth = [sweep("ouster", i) for i in range(3)]
    stamps = T0_NS + np.arange(60) * 5_000_000
    acc, gyr = np.random.default_rng(8).normal(size=(2, 60, 3))
    with BagWriter(small, compression=compression) as writer:
        for cloud, stamp_ns, _, _ in truth:
            writer.write_pointcloud2("/points", stamp_ns, "lidar", cloud)
        writer.write_imu_batch("/imu", stamps, "imu", acc, gyr)
    big = tmp_path / "big.bag"
    shift_past_4gib(small, big)
    if big.stat().st_blocks * 512 > 100e6:
        pytest.skip(f"{tmp_path} does not keep sparse files sparse")
    assert big.stat().st_size > 2**32
    with SequenceReader(big) as reader:
        conns = reader._connections("/imu")
        assert (
            min(c.owner.chunks[e.chunk_pos].datapos for c in conns for e in c.owner.indexes[c.id])
            > 2**32
        )
        direct = ros1_direct_messages(conns)
        assert (direct is None) == (compression is not None)
        info = reader.info()
        scans = list(reader.scans())
        imu = reader.imu()
        stamps_read = reader.header_stamps("/points")
    assert info.scan_count == 3 and info.storage["compression"] == [compression or "none"]
    assert_scans_match(scans, truth)
    np.testing.assert_array_equal(imu.acc, acc)
    np.testing.assert_array_equal(imu.gyr, gyr)
    np.testing.assert_array_equal(stamps_read, [t[1] for t in truth])


# -- LiDAR/IMU time offset -----------------------------------------------------------------------
@pytest.fixture(scope="module")
def handheld_motion():
    """Exact poses at 10 Hz and a noisy, biased 400 Hz gyro of a simulated handheld walk."""
    from paloc.sim.imu import ImuNoise, simulate_imu
    from paloc.sim.scenes import build_scene
    from paloc.sim.simulate import SimConfig, build_trajectory

    cfg = SimConfig(scene="mcr", platform="handheld", seconds=20, seed=3)
    traj, _ = build_trajectory(cfg, build_scene("mcr"))
    imu = simulate_imu(traj, 400, 20, 9.81, ImuNoise(gyro_bias0=(2e-3, -1e-3, 1e-3)), 3)
    stamps = np.arange(0, 19.9, 0.1)
    R, p = traj.pose(stamps)
    poses = np.tile(np.eye(4), (len(stamps), 1, 1))
    poses[:, :3, :3], poses[:, :3, 3] = R, p
    return stamps, poses, imu


def noisy_rotations(poses: np.ndarray, sigma: float, seed: int = 0) -> np.ndarray:
    """The poses' rotations, each perturbed by an independent random rotation of ``sigma``
    rad per axis: the error of a scan-to-map odometry is one of each pose."""
    from scipy.spatial.transform import Rotation

    noise = np.random.default_rng(seed).normal(0, sigma, (len(poses), 3))
    return Rotation.from_rotvec(noise).as_matrix() @ poses[:, :3, :3]


@pytest.mark.parametrize("true", [0.0, 0.03, -0.045])
def test_time_offset_is_estimated_from_turn_angles(handheld_motion, true):
    """Odometry orientations with 1 mrad of noise per pose and axis (KISS-ICP's order) against
    a gyro whose stamps run ``true`` s ahead; the estimate is within 3 standard errors and 5 ms."""
    from paloc.engine.imu_lidar_offset import estimate_time_offset
    from paloc.io.types import ImuData

    stamps, poses, imu = handheld_motion
    rotations = noisy_rotations(poses, 1e-3)
    est = estimate_time_offset(stamps, rotations, ImuData(imu.t + true, imu.acc, imu.gyr))
    assert est.observable and est.pairs > 100
    assert abs(est.offset - true) < min(5e-3, 3 * est.std + 1e-4)
    assert est.std < 3e-3 and "ms (IMU stamps ahead" in est.label


def test_a_window_of_scans_beats_consecutive_scans_on_noisy_poses(handheld_motion):
    """Pose noise of 3 mrad: consecutive scans (a 0.1 s window) leave the offset unobservable,
    windows of 0.5 s find it within 5 ms with a smaller standard error."""
    from paloc.engine.imu_lidar_offset import estimate_time_offset
    from paloc.io.types import ImuData

    stamps, poses, imu = handheld_motion
    rotations = noisy_rotations(poses, 3e-3, seed=1)
    shifted = ImuData(imu.t + 0.03, imu.acc, imu.gyr)
    step = estimate_time_offset(stamps, rotations, shifted, window=0.1)
    windows = estimate_time_offset(stamps, rotations, shifted, window=0.5)
    assert windows.observable and abs(windows.offset - 0.03) < 5e-3
    assert not step.observable and windows.std < step.std


def test_time_offset_of_a_still_sensor_is_not_observable(handheld_motion):
    from paloc.engine.imu_lidar_offset import estimate_time_offset
    from paloc.io.types import ImuData

    stamps, poses, imu = handheld_motion
    still = np.tile(np.eye(3), (len(poses), 1, 1))
    est = estimate_time_offset(stamps, still, ImuData(imu.t, imu.acc, np.zeros_like(imu.gyr)))
    assert not est.observable and est.offset is None and "not observable" in est.label


# -- paloc inspect -----------------------------------------------------------------------------
def test_inspect_reports_what_a_run_needs_to_know(tmp_path):
    """A split ROS2 bag: Ouster clouds with zero returns, a g-unit IMU with a gap, /tf_static."""
    import json

    from typer.testing import CliRunner

    from paloc.cli import app

    parts = []
    for part in range(2):
        parts.append(tmp_path / f"p{part}")
        with BagWriter(parts[-1], "mcap", compression="zstd") as writer:
            if part == 0:
                msg = {
                    "transforms": [
                        tf("os_sensor", "os_lidar", *OS_LIDAR),
                        tf("os_sensor", "os_imu", *OS_IMU),
                    ]
                }
                writer.write("/tf_static", "tf2_msgs/msg/TFMessage", T0_NS, msg)
            for i in range(3 * part, 3 * part + 3):
                cloud, stamp_ns, _, _ = sweep("ouster", i)
                cloud["x"][:, :8] = cloud["y"][:, :8] = cloud["z"][:, :8] = 0.0
                writer.write_pointcloud2("/os_cloud_node/points", stamp_ns, "os_lidar", cloud)
            stamps = T0_NS + np.arange(60 * part, 60 * part + 60) * 5_000_000
            keep = (stamps - T0_NS) // 5_000_000 % 60 != 30  # one IMU message lost per file
            acc = np.tile([0.0, 0.0, 1.0], (keep.sum(), 1))
            writer.write_imu_batch(
                "/os_cloud_node/imu", stamps[keep], "os_imu", acc, np.zeros((keep.sum(), 3))
            )
    bag = join_split_ros2(parts, tmp_path / "rec")
    runner = CliRunner()
    result = runner.invoke(app, ["inspect", str(bag), "--json", "--offset-scans", "6"])
    assert result.exit_code == 0, result.output
    info = json.loads(result.stdout)
    assert info["storage"] == {
        "files": ["rec_0.mcap", "rec_1.mcap"],
        "compression": ["none", "zstd per message"],
    }
    assert info["first_scans"]["zero_share"] == pytest.approx(8 / 128)
    assert info["first_scans"]["nan_share"] > 0
    assert info["imu_unit"]["unit"] == "g"
    assert info["imu_health"]["dropped"] == 2 and info["imu_health"]["gaps"] == 2
    assert info["extrinsic"]["source"] == "/tf_static (os_imu <- os_sensor <- os_lidar)"
    assert info["time_offset"]["observable"] is False  # a still sensor
    text = runner.invoke(
        app, ["inspect", str(bag), "--offset-scans", "0"], env={"COLUMNS": "200", "NO_COLOR": "1"}
    ).output
    for expected in (
        "split over 2 files, compression none, zstd per message",
        "(0, 0, 0) 6.2%",
        "g, converted to m/s^2",
        "2 dropped in 2 gaps",
        "T_imu_lidar: /tf_static (os_imu <- os_sensor <- os_lidar)",
    ):
        assert expected in text, expected
    assert "time offset" not in text  # skipped with --offset-scans 0
