"""The Ouster pcap reader: a real OS1-128 recording against ouster-sdk's counts and its map,
synthetic pcaps of every profile and container variant against Ouster's XYZ formula, hostile
files, the metadata layouts, ``paloc inspect`` and the bag converter read back."""

from __future__ import annotations

import json
import struct
import tracemalloc
from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner

from helpers.ouster_pcap import (
    IMU_PORT,
    LIDAR_PORT,
    Datagram,
    imu_packet,
    lidar_packets,
    metadata,
    polar_xyz,
    write_pcap,
)
from helpers.real_data import JSON, MAP, PCAP, require_real
from paloc.cli import app
from paloc.errors import InputFileError
from paloc.io.bag_reader import SequenceReader
from paloc.io.ouster_bag import IMU_TOPIC, POINTS_TOPIC, convert_ouster
from paloc.io.ouster_metadata import OusterMetadata
from paloc.io.ouster_pcap import find_metadata, read_frames, read_imu, read_sweeps
from paloc.io.ouster_xyz import xyz_lut

SDK_VALID = [107647, 107357, 107532]  # valid returns per sweep, as ouster-sdk 1.0.1 decodes them
WIDE = {"COLUMNS": "200", "NO_COLOR": "1"}
T0 = 5_000_000_000  # sensor clock of the synthetic frames, ns


@pytest.fixture(scope="module")
def real() -> Path:
    require_real()
    return PCAP


@pytest.fixture(scope="module")
def real_scans(real):
    return list(read_sweeps(real, OusterMetadata.load(JSON)))


# -- the real recording ----------------------------------------------------------------------
def test_real_sample_decodes_as_ouster_sdk_counts(real, real_scans):
    assert find_metadata(real) == JSON  # the JSON's stem begins the pcap's
    meta = OusterMetadata.load(JSON)
    assert (meta.profile.name, meta.pixels_per_column, meta.columns_per_frame) == (
        "RNG15_RFL8_NIR8",
        128,
        1024,
    )
    assert [len(s) for s in real_scans] == SDK_VALID
    for scan in real_scans:
        assert scan.points.dtype == np.float32 and np.isfinite(scan.points).all()
        assert not (scan.points == 0).all(axis=1).any()
        assert scan.dropped_zero == scan.dropped == 128 * 1024 - len(scan)
        assert scan.times.min() >= 0.0 and scan.times.max() < meta.sweep_period
        assert (np.diff(scan.times) >= 0).all()  # column by column
        column_times = np.unique(scan.times)
        assert len(column_times) == 1024 and (np.diff(column_times) > 0).all()
        assert scan.ring.min() == 0 and scan.ring.max() == 127
        assert scan.intensity is not None and scan.intensity.max() > 0
    stamps = np.array([s.stamp for s in real_scans])
    np.testing.assert_allclose(np.diff(stamps), 0.1, atol=1e-3)
    assert stamps[0] == 991.58736452  # first column, 991587364520 ns on the sensor clock


def test_real_sweep_lies_on_the_real_map(real, real_scans):
    """The map was built from these sweeps in sweep 0's frame: sweep 0 lies on it; the same
    points without the lidar-to-sensor transform (yawed 180 deg) do not."""
    from scipy.spatial import cKDTree

    from paloc.io.map_loader import load_map

    tree = cKDTree(load_map(MAP).points)
    points = real_scans[0].points.astype(np.float64)
    median = float(np.median(tree.query(points)[0]))
    assert median < 0.05
    unturned = points * [-1.0, -1.0, 1.0] - [0, 0, 0.03618]
    assert float(np.median(tree.query(unturned)[0])) > 10 * median


def test_real_imu_in_si_units(real):
    imu = read_imu(real, OusterMetadata.load(JSON))
    assert len(imu) == 30
    np.testing.assert_allclose(np.diff(imu.t), 0.01, atol=1e-4)
    # first sample: 0.366 / 0.0735 / 1.035 g and 0.824 / -1.472 / -0.374 deg/s in the packet
    np.testing.assert_allclose(
        imu.acc[0], np.array([0.3662109375, 0.0734863, 1.0349121]) * 9.80665, rtol=1e-6
    )
    np.testing.assert_allclose(
        np.rad2deg(imu.gyr[0]), [0.823974609375, -1.47247314, -0.37384033], rtol=1e-6
    )
    assert 9.0 < np.median(np.linalg.norm(imu.acc, axis=1)) < 11.5


def test_real_sample_fragmented_at_1500_bytes_decodes_the_same(real, real_scans, tmp_path):
    """A capture on a 1500-byte MTU holds each 8448-byte lidar packet as 6 IPv4 fragments."""
    meta = OusterMetadata.load(JSON)
    datagrams = [
        Datagram(d.dst_port, d.payload, d.capture_ns) for d in _datagrams(real, {7502, 7503})
    ]
    path = write_pcap(tmp_path / "frag.pcap", datagrams, mtu=1500, order=">", nano=True)
    scans = list(read_sweeps(path, meta))
    assert [len(s) for s in scans] == SDK_VALID
    for a, b in zip(scans, real_scans, strict=True):
        assert a.stamp == b.stamp
        np.testing.assert_array_equal(a.points, b.points)
    assert len(read_imu(path, meta)) == 30


def _datagrams(path, ports):
    from paloc.io.udp_datagrams import UdpReader

    return list(UdpReader(path, ports))


# -- synthetic recordings --------------------------------------------------------------------
def frame_images(meta: dict, seed: int = 0):
    """A known range pattern: ranges growing with beam and column, a few zeros."""
    fmt = meta["data_format"]
    h, w = fmt["pixels_per_column"], fmt["columns_per_frame"]
    rng = np.random.default_rng(seed)
    range_mm = (2000 + 1000 * np.arange(h)[:, None] + 37 * np.arange(w)[None, :]).astype(np.int64)
    range_mm[rng.random((h, w)) < 0.1] = 0
    if fmt["udp_profile_lidar"] == "RNG15_RFL8_NIR8":
        range_mm = range_mm // 8 * 8  # 8 mm units
    refl = rng.integers(0, 256, (h, w))
    ts = T0 + np.arange(w) * 1_562_500  # 64 columns over 0.1 s
    return range_mm, refl, ts


def synthetic(tmp_path, meta, frames=2, imu=True, name="rec", **pcap_options):
    """A pcap of ``frames`` frames (and IMU packets) and its JSON beside it."""
    datagrams = []
    for k in range(frames):
        range_mm, refl, ts = frame_images(meta, seed=k)
        for p in lidar_packets(meta, range_mm, refl, ts + k * 100_000_000, frame_id=100 + k):
            datagrams.append(Datagram(LIDAR_PORT, p))
        if imu:
            datagrams.append(
                Datagram(IMU_PORT, imu_packet(T0 + k * 100_000_000, (0, 0, 1), (0, 0, 90)))
            )
    path = write_pcap(tmp_path / f"{name}.pcap", datagrams, **pcap_options)
    (tmp_path / f"{name}.json").write_text(json.dumps(meta))
    return path


PROFILES = ["LEGACY", "RNG19_RFL8_SIG16_NIR16", "RNG15_RFL8_NIR8"]
CONTAINERS = {
    "plain": {},
    "big-endian ns": {"order": ">", "nano": True},
    "vlan, fragments": {"vlan": True, "mtu": 1500},
    "sll, small fragments": {"sll": True, "mtu": 576},
    "fragments last first": {"mtu": 1000, "reverse": True},
}


@pytest.mark.parametrize("profile", PROFILES)
@pytest.mark.parametrize("container", list(CONTAINERS))
def test_synthetic_pcap_decodes_to_ouster_xyz(tmp_path, profile, container):
    meta_dict = metadata(profile)
    path = synthetic(tmp_path, meta_dict, **CONTAINERS[container])
    meta = OusterMetadata.load(find_metadata(path))
    frames = list(read_frames(path, meta))
    assert [f.frame_id for f in frames] == [100, 101]
    for k, frame in enumerate(frames):
        range_mm, refl, ts = frame_images(meta_dict, seed=k)
        np.testing.assert_array_equal(frame.range_mm, range_mm)  # flag bits masked off
        np.testing.assert_array_equal(frame.reflectivity, refl)
        np.testing.assert_array_equal(frame.timestamp_ns, ts + k * 100_000_000)
        expected = polar_xyz(meta_dict, range_mm)
        np.testing.assert_allclose(xyz_lut(meta)(frame.range_mm), expected, atol=1e-9, rtol=0)
    scans = list(read_sweeps(path, meta))
    range_mm, refl, ts = frame_images(meta_dict)
    take = (range_mm > 0).T  # column by column
    expected = polar_xyz(meta_dict, range_mm).transpose(1, 0, 2)[take]
    np.testing.assert_allclose(scans[0].points, expected, atol=1e-5, rtol=0)
    np.testing.assert_array_equal(scans[0].ring, np.nonzero(take)[1])
    np.testing.assert_array_equal(scans[0].intensity, refl.T[take])
    np.testing.assert_allclose(scans[0].times, ((ts - T0) * 1e-9)[np.nonzero(take)[0]], atol=1e-12)
    assert scans[0].stamp == T0 * 1e-9 and scans[1].stamp == pytest.approx(T0 * 1e-9 + 0.1)
    imu = read_imu(path, meta)
    np.testing.assert_allclose(imu.acc, [[0, 0, 9.80665]] * 2)
    np.testing.assert_allclose(imu.gyr, [[0, 0, np.pi / 2]] * 2)


def test_simple_geometry_is_plain_polar(tmp_path):
    """Beams from the origin, no transform: beam 8 of 16 (altitude 1 deg) at column 16 of 64
    (encoder angle 3/4 turn) lies at (0, -r cos 1deg, r sin 1deg)... for altitude 15-2*i deg."""
    meta_dict = metadata("RNG19_RFL8_SIG16_NIR16", simple=True)
    path = synthetic(tmp_path, meta_dict, frames=1)
    frame = next(read_frames(path, OusterMetadata.load(path.with_suffix(".json"))))
    xyz = xyz_lut(OusterMetadata.load(path.with_suffix(".json")))(frame.range_mm)
    r, alt = frame.range_mm[8, 16] * 1e-3, np.deg2rad(meta_dict["beam_altitude_angles"][8])
    np.testing.assert_allclose(xyz[8, 16], [0.0, -r * np.cos(alt), r * np.sin(alt)], atol=1e-12)


def test_columns_without_the_valid_bit_have_no_points(tmp_path):
    meta_dict = metadata("RNG15_RFL8_NIR8")
    range_mm, refl, ts = frame_images(meta_dict)
    valid = np.ones(64, bool)
    valid[20:24] = False
    packets = lidar_packets(meta_dict, range_mm, refl, ts, 7, valid=valid)
    path = write_pcap(tmp_path / "cols.pcap", [Datagram(LIDAR_PORT, p) for p in packets])
    (tmp_path / "cols.json").write_text(json.dumps(meta_dict))
    (scan,) = read_sweeps(path, OusterMetadata.load(tmp_path / "cols.json"))
    assert len(scan) == int((range_mm[:, valid] > 0).sum())
    assert scan.dropped_zero == 16 * 60 - len(scan)


def test_streaming_memory_does_not_grow_with_the_recording(tmp_path):
    meta_dict = metadata("RNG15_RFL8_NIR8", pixels=32, columns=512)
    peaks = []
    for frames in (3, 30):
        path = synthetic(tmp_path, meta_dict, frames=frames, imu=False, name=f"n{frames}")
        meta = OusterMetadata.load(path.with_suffix(".json"))
        tracemalloc.start()
        count = sum(1 for _ in read_sweeps(path, meta))
        peaks.append(tracemalloc.get_traced_memory()[1])
        tracemalloc.stop()
        assert count == frames
    assert peaks[1] < 1.5 * peaks[0]


# -- hostile input ---------------------------------------------------------------------------
@pytest.fixture
def good(tmp_path):
    return synthetic(tmp_path, metadata("RNG15_RFL8_NIR8"), frames=2)


def assert_one_line(err: pytest.ExceptionInfo, path: Path, *words: str):
    text = str(err.value)
    assert "\n" not in text and text.startswith(str(path))
    for word in words:
        assert word in text, text


def test_truncated_pcap(good, tmp_path):
    cut = tmp_path / "cut.pcap"
    cut.write_bytes(good.read_bytes()[: 24 + 16 + 2000])
    meta = OusterMetadata.load(good.with_suffix(".json"))
    with pytest.raises(InputFileError) as err:
        list(read_sweeps(cut, meta))
    assert_one_line(err, cut, "truncated: record at byte 1362 promises 1322 bytes, 662")
    header = tmp_path / "header.pcap"
    header.write_bytes(good.read_bytes()[:20])
    with pytest.raises(InputFileError) as err:
        list(read_sweeps(header, meta))
    assert_one_line(err, header, "not a pcap")


def test_corrupt_record_header_and_not_a_pcap(good, tmp_path):
    data = bytearray(good.read_bytes())
    struct.pack_into("<I", data, 24 + 8, 10_000_000)  # captured length of the first record
    bad = tmp_path / "bad.pcap"
    bad.write_bytes(bytes(data))
    meta = OusterMetadata.load(good.with_suffix(".json"))
    with pytest.raises(InputFileError) as err:
        list(read_sweeps(bad, meta))
    assert_one_line(err, bad, "corrupt record header at byte 24")
    for name, head in (("ng.pcap", b"\x0a\x0d\x0d\x0a" + bytes(40)), ("txt.pcap", b"hello" * 10)):
        (tmp_path / name).write_bytes(head)
        with pytest.raises(InputFileError) as err:
            list(read_sweeps(tmp_path / name, meta))
        assert_one_line(err, tmp_path / name, "pcapng" if "ng" in name else "not a pcap")


@pytest.mark.parametrize("mtu", [None, 576])
def test_capture_cut_by_its_snaplen(tmp_path, mtu):
    """tcpdump's old default snaplen (96 B) keeps the headers only: the lidar port is named."""
    path = synthetic(tmp_path, metadata("RNG15_RFL8_NIR8"), frames=1, snaplen=96, mtu=mtu)
    with pytest.raises(InputFileError) as err:
        list(read_sweeps(path, OusterMetadata.load(path.with_suffix(".json"))))
    assert_one_line(err, path, "UDP datagram to port 7502 cut to", "tcpdump -s 0")


def test_corrupt_fragment(tmp_path):
    """Two fragments at the same offset with different bytes, and one past 64 KiB."""
    meta_dict = metadata("RNG15_RFL8_NIR8")
    path = synthetic(tmp_path, meta_dict, frames=1, imu=False, mtu=576)  # 3 fragments each
    data = bytearray(path.read_bytes())
    records, at = [], 24
    while at < len(data):
        n = struct.unpack_from("<I", data, at + 8)[0]
        records.append((at, bytes(data[at : at + 16 + n])))
        at += 16 + n
    twin = bytearray(records[1][1])
    twin[-1] ^= 0xFF  # same fragment header, one byte different
    overlap = tmp_path / "overlap.pcap"
    overlap.write_bytes(bytes(data[: records[2][0]]) + bytes(twin) + bytes(data[records[2][0] :]))
    meta = OusterMetadata.load(path.with_suffix(".json"))
    with pytest.raises(InputFileError) as err:
        list(read_sweeps(overlap, meta))
    assert_one_line(err, overlap, "corrupt IPv4 fragment", "overlapping fragments differ")
    far = bytearray(data)
    frag_at = records[1][0] + 16 + 14 + 6  # flags/offset of the second fragment's IP header
    struct.pack_into(">H", far, frag_at, 0x2000 | 8190)
    beyond = tmp_path / "beyond.pcap"
    beyond.write_bytes(bytes(far))
    with pytest.raises(InputFileError) as err:
        list(read_sweeps(beyond, meta))
    assert_one_line(err, beyond, "corrupt IPv4 fragment", "65535")


def test_fuzzed_pcaps_decode_or_raise_input_file_errors(tmp_path):
    """Flipped, cut and deleted bytes in a fragmented pcap: sweeps or an InputFileError."""
    path = synthetic(tmp_path, metadata("RNG19_RFL8_SIG16_NIR16"), frames=2, mtu=1000)
    meta = OusterMetadata.load(path.with_suffix(".json"))
    data = path.read_bytes()
    rng = np.random.default_rng(3)
    outcomes = {"sweeps": 0, "error": 0}
    for k in range(80):
        b = bytearray(data)
        at = int(rng.integers(24, len(b) - 64))
        if k % 3 == 0:
            b[at : at + 4] = rng.integers(0, 256, 4).astype(np.uint8).tobytes()
        elif k % 3 == 1:
            b = b[:at]
        else:
            del b[at : at + int(rng.integers(1, 3000))]
        fuzzed = tmp_path / "fuzzed.pcap"
        fuzzed.write_bytes(bytes(b))
        try:
            list(read_sweeps(fuzzed, meta))
            read_imu(fuzzed, meta)
            outcomes["sweeps"] += 1
        except InputFileError as err:
            assert "\n" not in str(err) and str(err).startswith(str(fuzzed))
            outcomes["error"] += 1
    assert outcomes["sweeps"] and outcomes["error"]


def test_wrong_port_and_no_lidar_packets(tmp_path):
    meta_dict = metadata("RNG15_RFL8_NIR8", lidar_port=7600)
    path = synthetic(tmp_path, meta_dict, frames=1)  # packets on 7502, metadata says 7600
    meta = OusterMetadata.load(path.with_suffix(".json"))
    with pytest.raises(InputFileError) as err:
        list(read_sweeps(path, meta))
    assert_one_line(err, path, "no Ouster lidar packets on UDP port 7600", "port 7502: 4 x 1280 B")
    assert len(list(read_sweeps(path, meta, lidar_port=LIDAR_PORT))) == 1  # the override
    imu_only = write_pcap(
        tmp_path / "imu.pcap", [Datagram(IMU_PORT, imu_packet(T0, (0, 0, 1), (0, 0, 0)))]
    )
    with pytest.raises(InputFileError) as err:
        list(read_sweeps(imu_only, OusterMetadata.from_dict(metadata(lidar_port=None))))
    assert_one_line(err, imu_only, "no Ouster lidar packets of 1280 B on any UDP port")


def test_packet_of_the_wrong_size_for_the_profile(good, tmp_path):
    wrong = metadata("RNG19_RFL8_SIG16_NIR16")  # the packets are RNG15_RFL8_NIR8
    (tmp_path / "wrong.json").write_text(json.dumps(wrong))
    meta = OusterMetadata.load(tmp_path / "wrong.json")
    with pytest.raises(InputFileError) as err:
        list(read_sweeps(good, meta))
    assert_one_line(
        err, good, "lidar packet of 1280 B", "wrong.json", "RNG19_RFL8_SIG16_NIR16", "3328 B"
    )


def test_packets_of_another_sensor(good, tmp_path):
    other = metadata("RNG15_RFL8_NIR8")
    other["prod_sn"] = "992100000999"
    (tmp_path / "other.json").write_text(json.dumps(other))
    with pytest.raises(InputFileError) as err:
        list(read_sweeps(good, OusterMetadata.load(tmp_path / "other.json")))
    assert_one_line(err, good, "serial number 992100000123", "992100000999")


def _drop(*keys: str):
    def change(doc: dict) -> None:
        *parents, last = keys
        for key in parents:
            doc = doc[key]
        del doc[last]

    return change


def _set(value, *keys: str):
    def change(doc: dict) -> None:
        *parents, last = keys
        for key in parents:
            doc = doc[key]
        doc[last] = value

    return change


BAD_METADATA = {
    "not json": ("{not json", ["not valid JSON", "line 1"]),
    "not an object": ("[1, 2]", ["metadata is not a JSON object"]),
    "no altitudes": (_drop("beam_altitude_angles"), ["beam_altitude_angles is missing"]),
    "no columns per packet": (
        _drop("data_format", "columns_per_packet"),
        ["data_format.columns_per_packet is missing"],
    ),
    "15 azimuths": (_set([0.0] * 15, "beam_azimuth_angles"), ["list of 16", "15 values"]),
    "short transform": (_set([1, 0], "lidar_to_sensor_transform"), ["lidar_to_sensor"]),
    "text angle": (_set(["x"] * 16, "beam_altitude_angles"), ["beam_altitude_angles"]),
    "nan angle": (_set([float("nan")] * 16, "beam_altitude_angles"), ["finite numbers"]),
    "negative pixels": (
        _set(-4, "data_format", "pixels_per_column"),
        ["pixels_per_column must be an integer"],
    ),
    "dual returns": (
        _set("RNG19_RFL8_SIG16_NIR16_DUAL", "data_format", "udp_profile_lidar"),
        ["does not decode"],
    ),
    "no mode": (_drop("lidar_mode"), ["lidar_mode is missing"]),
}


@pytest.mark.parametrize("case", list(BAD_METADATA))
def test_bad_metadata_json(tmp_path, case):
    change, words = BAD_METADATA[case]
    path = tmp_path / "meta.json"
    if isinstance(change, str):
        path.write_text(change)
    else:
        doc = metadata()
        change(doc)
        path.write_text(json.dumps(doc))
    with pytest.raises(InputFileError) as err:
        OusterMetadata.load(path)
    assert_one_line(err, path, *words)


def test_missing_metadata_names_the_pcap(good, tmp_path):
    lone = tmp_path / "sub" / "lone.pcap"
    lone.parent.mkdir()
    lone.write_bytes(good.read_bytes())
    (tmp_path / "sub" / "a.json").write_text("{}")
    (tmp_path / "sub" / "b.json").write_text("{}")
    with pytest.raises(InputFileError) as err:
        find_metadata(lone)
    assert_one_line(err, lone, "lone.json", "--meta")


def nested(doc: dict) -> dict:
    """The same metadata in the nested layout of firmware 2.4+ / ouster-sdk."""
    fmt = dict(doc["data_format"], fps=10)
    beam_to_lidar = np.eye(4)
    beam_to_lidar[0, 3] = doc["lidar_origin_to_beam_origin_mm"]
    info_keys = ("prod_line", "prod_sn", "build_rev", "initialization_id")
    return {
        "sensor_info": {k: doc[k] for k in info_keys},
        "lidar_data_format": fmt,
        "beam_intrinsics": {
            "beam_altitude_angles": doc["beam_altitude_angles"],
            "beam_azimuth_angles": doc["beam_azimuth_angles"],
            "lidar_origin_to_beam_origin_mm": doc["lidar_origin_to_beam_origin_mm"],
            "beam_to_lidar_transform": beam_to_lidar.reshape(-1).tolist(),
        },
        "lidar_intrinsics": {"lidar_to_sensor_transform": doc["lidar_to_sensor_transform"]},
        "imu_intrinsics": {"imu_to_sensor_transform": doc["imu_to_sensor_transform"]},
        "config_params": {k: doc[k] for k in ("lidar_mode", "udp_port_lidar", "udp_port_imu")},
    }


def test_nested_metadata_reads_like_the_flat_one(real):
    flat = json.loads(JSON.read_text())
    a, b = OusterMetadata.from_dict(flat, JSON), OusterMetadata.from_dict(nested(flat), "nested")
    for name in (
        "profile",
        "pixels_per_column",
        "columns_per_frame",
        "udp_port_lidar",
        "init_id",
        "serial",
    ):
        assert getattr(a, name) == getattr(b, name)
    np.testing.assert_array_equal(xyz_lut(a).direction_wh, xyz_lut(b).direction_wh)
    np.testing.assert_array_equal(xyz_lut(a).offset_wh, xyz_lut(b).offset_wh)
    missing = nested(flat)
    del missing["lidar_intrinsics"]
    with pytest.raises(InputFileError, match="lidar_intrinsics is missing"):
        OusterMetadata.from_dict(missing, "nested.json")


# -- inspect and the converter -----------------------------------------------------------------
def test_inspect_pcap(real):
    result = CliRunner().invoke(app, ["inspect", str(real)], env=WIDE)
    assert result.exit_code == 0, result.output
    assert "3 sweeps (3 complete), 10.00 Hz" in result.output
    assert "OS-1-128" in result.output and "RNG15_RFL8_NIR8" in result.output
    assert "mean 107512, min 107357, max 107647" in result.output
    assert "imu: 30 samples, 100.0 Hz" in result.output
    as_json = CliRunner().invoke(app, ["inspect", str(real), "--meta", str(JSON), "--json"])
    info = json.loads(as_json.output)
    assert info["kind"] == "ouster-pcap" and info["sweeps"] == 3 and info["imu_samples"] == 30


def test_inspect_pcap_errors_are_one_line(good, tmp_path):
    result = CliRunner().invoke(app, ["inspect", str(good), "--meta", str(tmp_path / "none.json")])
    assert result.exit_code != 0
    assert isinstance(result.exception, InputFileError) and "none.json" in str(result.exception)
    pcapng = tmp_path / "rec.pcapng"  # the pcapng hint comes before any metadata lookup
    pcapng.write_bytes(b"\x0a\x0d\x0d\x0a" + bytes(60))
    for args in (["inspect", str(pcapng)], ["convert-ouster", str(pcapng), "--out", "x.bag"]):
        result = CliRunner().invoke(app, args)
        assert isinstance(result.exception, InputFileError)
        assert "editcap -F pcap" in str(result.exception)


def test_convert_round_trip_through_sequence_reader(real, real_scans, tmp_path):
    out = tmp_path / "ouster.bag"
    result = CliRunner().invoke(app, ["convert-ouster", str(real), "--out", str(out)], env=WIDE)
    assert result.exit_code == 0, result.output
    assert "3 sweeps" in result.output and "30 IMU samples" in result.output
    imu = read_imu(real, OusterMetadata.load(JSON))
    with SequenceReader(out) as reader:
        assert (reader.lidar_topic, reader.imu_topic) == (POINTS_TOPIC, IMU_TOPIC)
        scans = list(reader.scans())
        got_imu = reader.imu()
        found = reader.extrinsic_from_tf()
    assert len(scans) == 3
    for scan, truth in zip(scans, real_scans, strict=True):
        assert scan.stamp == truth.stamp and scan.time_field == "t"
        np.testing.assert_array_equal(scan.points, truth.points)
        np.testing.assert_allclose(scan.times, truth.times, atol=1e-12, rtol=0)
        np.testing.assert_array_equal(scan.ring, truth.ring)
        np.testing.assert_array_equal(scan.intensity, truth.intensity)
    np.testing.assert_array_equal(got_imu.t, imu.t)
    np.testing.assert_allclose(got_imu.acc, imu.acc, atol=1e-12)
    np.testing.assert_allclose(got_imu.gyr, imu.gyr, atol=1e-12)
    assert found.path == ["os_imu", "os_sensor"]  # points are in os_sensor
    np.testing.assert_allclose(found.T[:3, 3], [-0.006253, 0.011775, -0.007645], atol=1e-9)


def test_convert_refuses_an_existing_bag_and_leaves_none_on_failure(good, tmp_path):
    meta = OusterMetadata.load(good.with_suffix(".json"))
    out = tmp_path / "x.bag"
    out.write_bytes(b"keep")
    from paloc.errors import ConfigError

    with pytest.raises(ConfigError):
        convert_ouster(good, meta, out)
    assert out.read_bytes() == b"keep"
    cut = tmp_path / "cut.pcap"
    cut.write_bytes(good.read_bytes()[:-100])
    with pytest.raises(InputFileError):
        convert_ouster(cut, meta, tmp_path / "y.bag")
    assert not (tmp_path / "y.bag").exists()
    summary = convert_ouster(good, meta, tmp_path / "z.mcap")
    assert (summary.sweeps, summary.imu_samples) == (2, 2)
