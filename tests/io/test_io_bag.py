"""BagWriter -> SequenceReader round trips (ROS1, MCAP, SQLite) and every bad-bag error."""

from __future__ import annotations

import logging
import tracemalloc

import numpy as np
import pytest

from helpers.bags import T0_NS, sweep, write_sequence
from paloc.errors import ConfigError, InputFileError
from paloc.io.bag_reader import SequenceReader
from paloc.io.bag_writer import BagWriter
from paloc.sim.point_layouts import TIME_FIELDS

FORMATS = {"ros1": "seq.bag", "mcap": "seq_mcap", "sqlite": "seq_sqlite"}


@pytest.fixture(scope="module")
def bags(tmp_path_factory):
    """One small ouster sequence per format."""
    root = tmp_path_factory.mktemp("bags")
    return {fmt: (root / name, write_sequence(root / name, fmt)) for fmt, name in FORMATS.items()}


@pytest.mark.parametrize("layout", ["ouster", "velodyne", "hesai", "livox", "notime"])
def test_layout_round_trip_in_all_formats(tmp_path, layout, caplog):
    decoded = {}
    for fmt, name in FORMATS.items():
        truth, _ = write_sequence(tmp_path / name, fmt, layout=layout, imu_rate=0)
        with caplog.at_level(logging.WARNING), SequenceReader(tmp_path / name) as reader:
            scans = list(reader.scans())
        assert len(scans) == len(truth)
        for scan, (_, stamp_ns, xyz, t_rel) in zip(scans, truth, strict=True):
            finite = np.isfinite(xyz).all(axis=1)
            assert scan.stamp == pytest.approx(stamp_ns * 1e-9, abs=1e-6)
            assert scan.dropped == int((~finite).sum()) > 0
            np.testing.assert_array_equal(scan.points, xyz[finite].astype(np.float32))
            np.testing.assert_allclose(scan.times, t_rel[finite], atol=1e-6, rtol=0)
            assert scan.time_field == (None if layout == "notime" else TIME_FIELDS[layout][0])
        decoded[fmt] = scans
    for other in ("mcap", "sqlite"):
        for a, b in zip(decoded["ros1"], decoded[other], strict=True):
            np.testing.assert_array_equal(a.points, b.points)
            np.testing.assert_array_equal(a.times, b.times)
    if layout == "notime":  # one warning per stream, naming the bag and topic
        warnings = [r.message for r in caplog.records if "no per-point time" in r.message]
        assert len(warnings) == len(FORMATS)
        assert all(":/points" in w for w in warnings)


@pytest.mark.parametrize("fmt", sorted(FORMATS))
def test_imu_round_trip(bags, fmt):
    path, (_, (imu_ns, acc, gyr)) = bags[fmt]
    with SequenceReader(path) as reader:
        imu = reader.imu()
    np.testing.assert_allclose(imu.t - T0_NS * 1e-9, (imu_ns - T0_NS) * 1e-9, atol=1e-6, rtol=0)
    assert np.all(np.diff(imu.t) > 0)
    np.testing.assert_array_equal(imu.acc, acc)
    np.testing.assert_array_equal(imu.gyr, gyr)


@pytest.mark.parametrize("fmt", sorted(FORMATS))
def test_info_reports_topics_rates_fields_and_counts(bags, fmt):
    path, (truth, (imu_ns, _, _)) = bags[fmt]
    with SequenceReader(path) as reader:
        info = reader.info()
    topics = {t.name: t for t in info.topics}
    assert set(topics) == {"/points", "/imu", "/odom"}
    assert topics["/points"].msgtype == "sensor_msgs/msg/PointCloud2"
    assert topics["/imu"].count == len(imu_ns) == info.imu_count
    assert topics["/imu"].rate_hz == pytest.approx(200, rel=1e-6)
    assert topics["/points"].rate_hz == pytest.approx(10, rel=1e-6)
    assert (info.lidar_topic, info.imu_topic) == ("/points", "/imu")
    assert info.scan_count == len(truth)
    assert [f["name"] for f in info.point_fields][:5] == ["x", "y", "z", "intensity", "t"]
    assert info.time_field == "t" and "relative ns" in info.time_convention
    assert info.organized and info.points_per_scan == 16 * 128
    assert info.start == pytest.approx(T0_NS * 1e-9)
    assert info.duration == pytest.approx(len(imu_ns) / 200 - 1 / 200, abs=1e-6)


def test_messages_returns_other_types_with_header_stamp(bags):
    path, _ = bags["mcap"]
    with SequenceReader(path) as reader:
        (stamp, odom), *rest = list(reader.messages("/odom"))
    assert not rest
    assert stamp == pytest.approx((T0_NS + 5) * 1e-9)
    assert odom.pose.pose.position.x == 1.5 and odom.child_frame_id == "base"
    assert odom.header.frame_id == "odom"


def test_scans_time_window(bags):
    path, (truth, _) = bags["ros1"]
    with SequenceReader(path) as reader:
        t1 = truth[1][1] * 1e-9
        got = [s.stamp for s in reader.scans(start=t1 - 0.01, stop=t1 + 0.05)]
    assert got == [pytest.approx(t1, abs=1e-6)]


def test_auto_selection_prefers_raw_topic_and_override_works(tmp_path):
    deskewed = sweep("velodyne", 0)[0]
    path = tmp_path / "two.bag"
    write_sequence(path, "ros1", scans=2, extra={"/deskewed_points": deskewed})
    with SequenceReader(path) as reader:
        assert reader.lidar_topic == "/points"
    with SequenceReader(path, lidar_topic="/deskewed_points") as reader:
        assert reader.lidar_topic == "/deskewed_points"
        assert reader.info().time_field == "time"


def test_wrong_topic_override_names_topic_and_lists_available(bags):
    path, _ = bags["sqlite"]
    with pytest.raises(ConfigError, match=r"'/velodyne_points'.*/imu.*/points"):
        SequenceReader(path, lidar_topic="/velodyne_points")
    with pytest.raises(ConfigError, match=r"'/imu' has type sensor_msgs/msg/Imu"):
        SequenceReader(path, lidar_topic="/imu")
    with pytest.raises(ConfigError, match="/no_imu"):
        SequenceReader(path, imu_topic="/no_imu")


def test_bag_without_pointcloud2(tmp_path):
    path = tmp_path / "imu_only.bag"
    with BagWriter(path) as writer:
        writer.write_imu_batch(
            "/imu", T0_NS + np.arange(10) * 5_000_000, "imu", np.zeros((10, 3)), np.zeros((10, 3))
        )
    with pytest.raises(InputFileError, match=r"no sensor_msgs/msg/PointCloud2 topic.*/imu"):
        SequenceReader(path)
    with SequenceReader(path, require_lidar=False) as reader:
        info = reader.info()
        assert info.lidar_topic is None and info.imu_count == 10


@pytest.mark.parametrize("fmt", sorted(FORMATS))
def test_truncated_bag_is_an_input_error(tmp_path, bags, fmt):
    path, _ = bags[fmt]
    file = path if path.is_file() else next(path.glob("*.mcap"), None) or next(path.glob("*.db3"))
    data = file.read_bytes()
    cut = tmp_path / ("cut" + file.suffix)
    cut.write_bytes(data[: len(data) // 2])
    with (
        pytest.raises(InputFileError, match=r"cut\.\w+: corrupt or truncated bag"),
        SequenceReader(cut) as reader,
    ):
        list(reader.scans())


@pytest.mark.parametrize("suffix", [".bag", ".mcap", ".db3"])
def test_garbage_bytes_are_not_a_bag(tmp_path, suffix):
    path = tmp_path / ("garbage" + suffix)
    path.write_bytes(np.random.default_rng(1).bytes(4096))
    with pytest.raises(InputFileError, match=r"garbage\.\w+: not a \w+ bag"):
        SequenceReader(path)


def test_missing_and_non_bag_paths(tmp_path):
    with pytest.raises(InputFileError, match="no such file"):
        SequenceReader(tmp_path / "missing.bag")
    (tmp_path / "notes.txt").write_text("hello")
    with pytest.raises(InputFileError, match="not a bag"):
        SequenceReader(tmp_path / "notes.txt")
    with pytest.raises(InputFileError, match="no metadata.yaml"):
        SequenceReader(tmp_path)
    (tmp_path / "empty.bag").write_bytes(b"")
    with pytest.raises(InputFileError, match="empty file"):
        SequenceReader(tmp_path / "empty.bag")


def test_writer_refuses_to_overwrite_and_rejects_unknown_format(tmp_path, bags):
    path, _ = bags["ros1"]
    with pytest.raises(ConfigError, match="exists"):
        BagWriter(path)
    with pytest.raises(ConfigError, match="format"):
        BagWriter(tmp_path / "x.bag", "rosbag3")


def _peak_while_scanning(path, scans: int) -> tuple[int, int]:
    with BagWriter(path, "mcap") as writer:
        for i in range(scans):
            cloud, stamp_ns, _, _ = sweep("ouster", i, rows=16, cols=512)
            writer.write_pointcloud2("/points", stamp_ns, "lidar", cloud)
    with SequenceReader(path) as reader:
        tracemalloc.start()
        count = sum(1 for _ in reader.scans())
        _, peak = tracemalloc.get_traced_memory()
        tracemalloc.stop()
    assert count == scans
    return peak, sum(f.stat().st_size for f in path.iterdir())


def test_scans_stream_one_at_a_time(tmp_path):
    """Peak memory while iterating does not grow with the bag and stays well below its size."""
    peak_short, _ = _peak_while_scanning(tmp_path / "short", 10)
    peak_long, long_bytes = _peak_while_scanning(tmp_path / "long", 40)
    assert long_bytes > 15e6
    assert peak_long < 1.2 * peak_short
    assert peak_long < long_bytes / 3


@pytest.mark.parametrize("fmt", ["ros1", "mcap"])
def test_imu_blocks_with_mixed_layouts_decode_exactly(tmp_path, fmt, monkeypatch):
    """Frame ids of two lengths on one topic: numpy blocks cannot apply, the fallback must."""
    path = tmp_path / ("mixed.bag" if fmt == "ros1" else "mixed")
    rng = np.random.default_rng(5)
    n = 50
    acc, gyr = rng.normal(size=(n, 3)), rng.normal(size=(n, 3))
    stamps = T0_NS + np.arange(n) * 2_500_000 + rng.integers(0, 999, n)
    with BagWriter(path, fmt) as writer:
        for i in range(n):
            writer.write_imu("/imu", int(stamps[i]), "imu" if i % 2 else "imu_link", acc[i], gyr[i])
    monkeypatch.setattr("paloc.io.bag_reader.IMU_BLOCK", 16)
    with SequenceReader(path, require_lidar=False) as reader:
        imu = reader.imu()
    np.testing.assert_array_equal(imu.acc, acc)
    np.testing.assert_array_equal(imu.gyr, gyr)
    np.testing.assert_allclose(imu.t - T0_NS * 1e-9, (stamps - T0_NS) * 1e-9, atol=1e-6, rtol=0)


@pytest.mark.parametrize(
    ("fmt", "compression"), [("ros1", "lz4"), ("ros1", "bz2"), ("mcap", "zstd"), ("sqlite", "zstd")]
)
def test_compressed_bags_decode_like_plain_ones(tmp_path, fmt, compression):
    truth = [sweep("velodyne", i) for i in range(2)]
    path = tmp_path / ("c.bag" if fmt == "ros1" else "c")
    with BagWriter(path, fmt, compression=compression) as writer:
        for cloud, stamp_ns, _, _ in truth:
            writer.write_pointcloud2("/points", stamp_ns, "lidar", cloud)
    with SequenceReader(path) as reader:
        scans = list(reader.scans())
    for scan, (cloud, _, xyz, _) in zip(scans, truth, strict=True):
        finite = np.isfinite(xyz).all(axis=1)
        np.testing.assert_array_equal(scan.points, xyz[finite].astype(np.float32))
        np.testing.assert_array_equal(scan.times, cloud["time"][finite].astype(np.float64))
    with pytest.raises(ConfigError, match="compression"):
        BagWriter(tmp_path / "x.bag", compression="zstd")


def test_directory_without_metadata_hints_at_the_storage_file(tmp_path, bags):
    path, _ = bags["mcap"]
    bare = tmp_path / "bare"
    bare.mkdir()
    (bare / "bare.mcap").write_bytes((path / f"{path.name}.mcap").read_bytes())
    with pytest.raises(InputFileError, match="pass the storage file itself, e.g. bare.mcap"):
        SequenceReader(bare)
    with SequenceReader(bare / "bare.mcap") as reader:
        assert reader.info().scan_count == 3


@pytest.mark.parametrize("fmt", sorted(FORMATS))
def test_corrupted_bytes_read_or_fail_with_an_input_error(tmp_path, bags, fmt):
    """Random byte damage: the bag still reads, or fails as InputFileError, never otherwise."""
    path, _ = bags[fmt]
    file = path if path.is_file() else next(path.glob("*.mcap"), None) or next(path.glob("*.db3"))
    data = file.read_bytes()
    failures = 0
    for seed in range(25):
        rng = np.random.default_rng(seed)
        damaged = bytearray(data)
        for pos in rng.integers(16, len(data) - 8, size=rng.integers(1, 20)):
            damaged[pos : pos + 8] = rng.bytes(8)
        bad = tmp_path / f"damaged_{seed}{file.suffix}"
        bad.write_bytes(bytes(damaged))
        try:
            with SequenceReader(bad, require_lidar=False) as reader:
                reader.info()
                for _ in reader.scans() if reader.lidar_topic else ():
                    pass
                reader.imu()
        except InputFileError as err:
            assert bad.name in str(err) and "\n" not in str(err)
            failures += 1
    assert failures > 0  # the damage did hit structure at least once


def test_directory_of_split_ros1_bags_reads_as_one_sequence(tmp_path):
    split = tmp_path / "split"
    split.mkdir()
    truth = [sweep("ouster", i) for i in range(4)]
    imu_ns = T0_NS + np.arange(80) * 5_000_000
    acc, gyr = np.random.default_rng(2).normal(size=(2, 80, 3))
    for part, (lo, hi) in enumerate([(0, 2), (2, 4)]):  # like `rosbag record --split`
        with BagWriter(split / f"rec_{part}.bag") as writer:
            for cloud, stamp_ns, _, _ in truth[lo:hi]:
                writer.write_pointcloud2("/points", stamp_ns, "lidar", cloud)
            s = slice(lo * 20, hi * 20)
            writer.write_imu_batch("/imu", imu_ns[s], "imu", acc[s], gyr[s])
    with SequenceReader(split) as reader:
        info = reader.info()
        stamps = [scan.stamp for scan in reader.scans()]
        imu = reader.imu()
    assert info.format == "ros1-split" and (info.scan_count, info.imu_count) == (4, 80)
    assert {t.name: t.rate_hz for t in info.topics}["/points"] == pytest.approx(10)
    np.testing.assert_allclose(stamps, [t[1] * 1e-9 for t in truth], atol=1e-6)
    np.testing.assert_array_equal(imu.acc, acc)
    (split / "junk.bag").write_bytes(b"not a bag")
    with pytest.raises(InputFileError, match="junk.bag: not a ros1 bag"):
        SequenceReader(split)


@pytest.mark.parametrize("fmt", sorted(FORMATS))
def test_generic_write_builds_nested_messages_from_dicts(tmp_path, fmt):
    path = tmp_path / ("g.bag" if fmt == "ros1" else "g")
    cov = np.arange(36, dtype=float)
    with BagWriter(path, fmt) as writer:
        writer.write(
            "/odom",
            "nav_msgs/msg/Odometry",
            T0_NS + 7,
            {
                "pose": {"pose": {"orientation": {"w": 1.0}}, "covariance": cov},
                "twist": {"twist": {"linear": {"x": 0.5}}},
            },
            frame_id="map",
        )
        writer.write("/note", "std_msgs/msg/String", T0_NS + 9, {"data": "hello"})
        stamped = {"header": {"stamp": T0_NS + 11, "frame_id": "map"}, "point": {"z": 2.0}}
        writer.write("/pt", "geometry_msgs/msg/PointStamped", T0_NS + 11, stamped)
        with pytest.raises(ConfigError, match="no field"):
            writer.write("/odom", "nav_msgs/msg/Odometry", T0_NS, {"poses": 1})
        with pytest.raises(ConfigError, match="unknown message type"):
            writer.write("/x", "my_msgs/msg/Nope", T0_NS, {})
    with SequenceReader(path, require_lidar=False) as reader:
        ((t_odom, odom),) = reader.messages("/odom")
        ((t_note, note),) = reader.messages("/note")
        ((t_pt, pt),) = reader.messages("/pt")
    np.testing.assert_array_equal(odom.pose.covariance, cov)
    assert odom.twist.twist.linear.x == 0.5 and odom.header.frame_id == "map"
    assert note.data == "hello" and t_note == pytest.approx((T0_NS + 9) * 1e-9)
    assert pt.point.z == 2.0 and pt.header.stamp.nanosec == 11
    assert t_odom == pytest.approx((T0_NS + 7) * 1e-9) and t_pt == pytest.approx(t_odom, abs=1e-8)


@pytest.mark.parametrize("compression", [None, "lz4"])
def test_ros1_imu_read_at_index_offsets_matches_chunk_reads(tmp_path, compression):
    from paloc.io.ros1_direct import ros1_direct_messages

    path = tmp_path / "direct.bag"
    truth, (imu_ns, acc, gyr) = write_sequence(path, "ros1", scans=3)
    if compression:
        lz4 = tmp_path / "lz4.bag"
        with BagWriter(lz4, compression=compression) as writer:
            for cloud, stamp_ns, _, _ in truth:
                writer.write_pointcloud2("/points", stamp_ns, "lidar", cloud)
            writer.write_imu_batch("/imu", imu_ns, "imu", acc, gyr)
        path = lz4
    with SequenceReader(path) as reader:
        direct = ros1_direct_messages(reader._connections("/imu"))
        if compression:
            assert direct is None  # compressed chunks: whole-chunk reads only
        else:
            via_chunks = [(t, raw) for _, t, raw in reader._raw_bytes("/imu")]
            assert [(t, raw) for _, t, raw in direct] == via_chunks
        imu = reader.imu()
    np.testing.assert_array_equal(imu.acc, acc)
    np.testing.assert_array_equal(imu.gyr, gyr)


def test_info_flags_a_constant_time_field(tmp_path):
    from helpers.bags import FUSIONPORTABLE

    cloud = np.zeros((4, 256), FUSIONPORTABLE)
    cloud["x"] = 5.0
    path = tmp_path / "fp.bag"
    with BagWriter(path) as writer:
        writer.write_pointcloud2("/os_cloud_node/points", T0_NS, "os_sensor", cloud)
    with SequenceReader(path) as reader:
        info = reader.info()
        (scan,) = reader.scans()
    assert info.time_field == "time" and "constant in the first scan" in info.time_convention
    assert scan.time_field is None and scan.times.max() == pytest.approx(0.1 * 255 / 256)


@pytest.mark.parametrize("fmt", sorted(FORMATS))
def test_imu_writer_bytes_equal_rosbags_serialization(tmp_path, fmt):
    """write_imu/write_imu_batch patch a template; the bytes must be what rosbags would write."""
    rng = np.random.default_rng(9)
    n = 30
    stamps = T0_NS + np.arange(n) * 2_500_000 + rng.integers(0, 999, n)
    acc, gyr = rng.normal(size=(n, 3)), rng.normal(size=(n, 3))
    acc_cov = np.diag([1e-4, 2e-4, 3e-4])
    fast, slow = (
        tmp_path / ("f.bag" if fmt == "ros1" else "f"),
        tmp_path / ("s.bag" if fmt == "ros1" else "s"),
    )
    with BagWriter(fast, fmt) as writer:
        writer.write_imu("/imu", int(stamps[0]), "imu_link", acc[0], gyr[0], acc_cov=acc_cov)
        writer.write_imu_batch("/imu", stamps[1:], "imu_link", acc[1:], gyr[1:], acc_cov=acc_cov)
    ocov = np.zeros(9)
    ocov[0] = -1
    with BagWriter(slow, fmt) as writer:  # field by field through rosbags' serializer
        for i in range(n):
            writer.write(
                "/imu",
                "sensor_msgs/msg/Imu",
                int(stamps[i]),
                {
                    "orientation": {"w": 1.0},
                    "orientation_covariance": ocov,
                    "angular_velocity": dict(zip("xyz", gyr[i].tolist(), strict=True)),
                    "linear_acceleration": dict(zip("xyz", acc[i].tolist(), strict=True)),
                    "linear_acceleration_covariance": acc_cov.reshape(-1),
                },
                frame_id="imu_link",
            )
    raws = []
    for path in (fast, slow):
        with SequenceReader(path, require_lidar=False) as reader:
            raws.append([(t, bytes(raw)) for _, t, raw in reader._raw_bytes("/imu")])
    assert raws[0] == raws[1] and len(raws[0]) == n
