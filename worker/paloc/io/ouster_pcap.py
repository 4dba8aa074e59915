"""Real Ouster recordings: a pcap of the sensor's UDP packets plus its metadata JSON.

Labs record Ouster sensors with Ouster Studio / ``ouster-cli`` or tcpdump, which leave a pcap
and the JSON; the engine reads bags. This reads the pcap in pure numpy (ouster-sdk pins old
rosbags and flask, so it cannot be a dependency): ``pcap_file`` streams the records,
``udp_datagrams`` reassembles the UDP datagrams, ``ouster_frames`` decodes the lidar packets
of one frame at a time and ``ouster_xyz`` turns range into XYZ. Scans follow the project's
conventions (``io/types.py``): points in metres in the sensor frame, ``Scan.stamp`` = the
first column's timestamp (sensor clock), ``Scan.times`` = each point's column timestamp
after it, points ordered by column then beam, ``ring`` = beam index, ``intensity`` =
reflectivity; pixels without a return are dropped and counted in ``dropped_zero``.
"""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from paloc.errors import InputFileError
from paloc.io.message_stamps import seconds
from paloc.io.ouster_frames import FrameAssembler, OusterFrame
from paloc.io.ouster_metadata import OusterMetadata
from paloc.io.ouster_profiles import IMU_PACKET_SIZE
from paloc.io.ouster_xyz import XyzLut, xyz_lut
from paloc.io.types import ImuData, Scan
from paloc.io.udp_datagrams import UdpReader, UdpStats

STANDARD_G = 9.80665
TIME_FIELD = "column timestamp"
IMU_DTYPE = np.dtype(
    {
        "names": ["sys_ns", "acc_ns", "gyr_ns", "acc", "gyr"],
        "formats": ["<u8", "<u8", "<u8", ("<f4", (3,)), ("<f4", (3,))],
        "offsets": [0, 8, 16, 24, 36],
        "itemsize": IMU_PACKET_SIZE,
    }
)


def find_metadata(pcap: str | Path) -> Path:
    """The metadata JSON beside a pcap: the same stem, else the JSON whose stem the pcap's
    begins with (``OS-1-128_1024x10.json`` for ``OS-1-128_1024x10_n3.pcap``), else the only
    JSON in the folder."""
    pcap = Path(pcap)
    same = pcap.with_suffix(".json")
    if same.is_file():
        return same
    jsons = sorted(p for p in pcap.parent.glob("*.json") if p.is_file())
    prefixes = [p for p in jsons if pcap.stem.startswith(p.stem)]
    if prefixes:
        return max(prefixes, key=lambda p: len(p.stem))
    if len(jsons) == 1:
        return jsons[0]
    found = f" ({len(jsons)} JSON files there, none named after it)" if jsons else ""
    raise InputFileError(
        pcap, f"no Ouster metadata beside it: looked for {same.name}{found}; give --meta JSON"
    )


def _port_summary(stats: UdpStats) -> str:
    if not stats.sizes:
        return f"{stats.records} records, no UDP datagrams"
    parts = [f"port {port}: {n} x {size} B" for (port, size), n in stats.sizes.most_common(4)]
    more = len(stats.sizes) - 4
    return ", ".join(parts) + (f" and {more} more" if more > 0 else "")


@dataclass
class PcapReadStats:
    """What ``read_frames`` met, filled while it runs."""

    udp: UdpStats = field(default_factory=UdpStats)
    lidar_packets: int = 0
    frames: int = 0
    late_packets: int = 0


def read_frames(
    pcap: str | Path,
    meta: OusterMetadata,
    lidar_port: int | None = None,
    stats: PcapReadStats | None = None,
) -> Iterator[OusterFrame]:
    """The organised frames of a pcap, one at a time, in file order.

    ``lidar_port`` overrides the metadata's ``udp_port_lidar``; without either, every UDP
    datagram of the lidar packet size is taken. InputFileError if the file holds no lidar
    packet, or one of the wrong size for the metadata.
    """
    pcap = Path(pcap)
    port = lidar_port or meta.udp_port_lidar
    reader = UdpReader(pcap, None if port is None else {port})
    stats = stats if stats is not None else PcapReadStats()
    stats.udp = reader.stats
    assembler = FrameAssembler(meta, str(pcap))
    for datagram in reader:
        if port is None and len(datagram.payload) != meta.packet_size:
            continue
        stats.lidar_packets += 1
        frame = assembler.add(datagram)
        if frame is not None:
            stats.frames += 1
            yield frame
    frame = assembler.finish()
    stats.late_packets = assembler.late
    if frame is not None:
        stats.frames += 1
        yield frame
    if not stats.lidar_packets:
        where = f"on UDP port {port}" if port else f"of {meta.packet_size} B on any UDP port"
        raise InputFileError(
            pcap,
            f"no Ouster lidar packets {where} ({meta.profile.name}, {meta.columns_per_packet} "
            f"x {meta.pixels_per_column}); the file holds {_port_summary(reader.stats)}",
        )


def frame_to_scan(frame: OusterFrame, lut: XyzLut) -> Scan:
    """A ``Scan`` of a frame: valid returns in column-then-beam order."""
    beams = frame.range_wh.shape[1]
    take = (frame.range_wh > 0) & frame.valid[:, None]  # (W, H): time order
    per_column = take.sum(axis=1)
    first = frame.first_ns
    column_t = (frame.timestamp_ns.astype(np.int64) - first) * 1e-9  # (W,)
    count = int(per_column.sum())
    missing = int(frame.valid.sum()) * beams - count
    return Scan(
        stamp=float(seconds(first)),
        points=lut.points(frame.range_wh, take),
        times=np.repeat(column_t, per_column),
        intensity=frame.reflectivity_wh[take].astype(np.float32),
        ring=np.broadcast_to(np.arange(beams, dtype=np.uint16), take.shape)[take],
        dropped=missing,
        dropped_zero=missing,
        time_field=TIME_FIELD,
    )


def read_sweeps(
    pcap: str | Path, meta: OusterMetadata, lidar_port: int | None = None
) -> Iterator[Scan]:
    """The sweeps of an Ouster pcap as ``Scan`` objects (see the module docstring)."""
    lut = xyz_lut(meta)
    for frame in read_frames(pcap, meta, lidar_port):
        yield frame_to_scan(frame, lut)


def imu_samples(
    pcap: str | Path, meta: OusterMetadata, imu_port: int | None = None
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(stamps ns int64, acc m/s^2, gyr rad/s) of the IMU packets (LEGACY IMU profile), in
    stamp order, one per stamp; see ``read_imu``."""
    pcap = Path(pcap)
    if meta.imu_profile != "LEGACY":
        raise InputFileError(
            meta.path, f"IMU profile {meta.imu_profile!r} is not supported (LEGACY only)"
        )
    port = imu_port or meta.udp_port_imu
    raw = bytearray()  # 48 B a sample, less than the float64 arrays returned
    for datagram in UdpReader(pcap, None if port is None else {port}):
        if len(datagram.payload) != IMU_PACKET_SIZE:
            if port is None:
                continue
            raise InputFileError(
                pcap,
                f"IMU packet of {len(datagram.payload)} B on UDP port {port} (record at byte "
                f"{datagram.offset}); a LEGACY IMU packet has {IMU_PACKET_SIZE}",
            )
        raw += datagram.payload
    samples = np.frombuffer(bytes(raw), dtype=IMU_DTYPE)
    stamps = samples["gyr_ns"].astype(np.int64)
    order = np.argsort(stamps, kind="stable")
    keep = order[np.r_[True, np.diff(stamps[order]) > 0]] if len(order) else order
    acc = samples["acc"][keep].astype(np.float64) * STANDARD_G
    return stamps[keep], acc, np.deg2rad(samples["gyr"][keep].astype(np.float64))


def read_imu(pcap: str | Path, meta: OusterMetadata, imu_port: int | None = None) -> ImuData:
    """The IMU samples of a pcap (LEGACY IMU profile: accelerometer in g, gyro in deg/s) in
    m/s^2 and rad/s, in the IMU frame (``meta.imu_to_sensor`` places it), stamped with the
    gyro timestamp as ouster-ros does; empty if the file holds no IMU packet."""
    stamps, acc, gyr = imu_samples(pcap, meta, imu_port)
    return ImuData(np.asarray(seconds(stamps), dtype=np.float64), acc, gyr)
