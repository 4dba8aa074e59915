"""What ``paloc inspect`` reports about an Ouster pcap: sensor, profile, sweeps, rate, IMU.

One pass over the lidar packets (no XYZ: a return is a non-zero range in a valid column) and
one over the IMU packets, so a user can see before converting or running whether the JSON fits
the pcap (the reader fails on a mismatch), how many sweeps are complete and at what rate.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np

from paloc.io.message_stamps import seconds
from paloc.io.ouster_metadata import OusterMetadata
from paloc.io.ouster_pcap import PcapReadStats, imu_samples, read_frames


@dataclass
class OusterPcapInfo:
    path: str
    metadata: str
    sensor: str  # product line, e.g. OS-1-128
    serial: str
    firmware: str
    lidar_mode: str
    profile: str
    imu_profile: str
    pixels_per_column: int
    columns_per_frame: int
    udp_port_lidar: int | None
    udp_port_imu: int | None
    packet_size: int
    lidar_packets: int = 0
    fragmented_datagrams: int = 0
    sweeps: int = 0
    complete_sweeps: int = 0  # every column of the column window valid
    points_per_sweep: dict = field(default_factory=dict)  # mean, min, max valid returns
    start: float | None = None  # first column of the first sweep, s (sensor clock)
    duration: float | None = None
    rate_hz: float | None = None  # sweeps per second from their first-column stamps
    imu_samples: int = 0
    imu_rate_hz: float | None = None
    imu_error: str | None = None  # why no IMU could be read (unsupported profile)

    def to_dict(self) -> dict:
        return asdict(self)


def describe_pcap(pcap: str | Path, meta: OusterMetadata) -> OusterPcapInfo:
    """Summary of a pcap read with ``meta``; InputFileError as the readers raise them."""
    window = meta.column_window
    width = (window[1] - window[0]) % meta.columns_per_frame + 1
    info = OusterPcapInfo(
        path=str(pcap),
        metadata=str(meta.path),
        sensor=meta.prod_line,
        serial=meta.serial,
        firmware=meta.firmware,
        lidar_mode=meta.lidar_mode,
        profile=meta.profile.name,
        imu_profile=meta.imu_profile,
        pixels_per_column=meta.pixels_per_column,
        columns_per_frame=meta.columns_per_frame,
        udp_port_lidar=meta.udp_port_lidar,
        udp_port_imu=meta.udp_port_imu,
        packet_size=meta.packet_size,
    )
    stats = PcapReadStats()
    counts, starts = [], []
    for frame in read_frames(pcap, meta, stats=stats):
        counts.append(int(((frame.range_wh > 0) & frame.valid[:, None]).sum()))
        starts.append(frame.first_ns)
        info.complete_sweeps += int(frame.valid.sum()) >= width
    info.lidar_packets = stats.lidar_packets
    info.fragmented_datagrams = stats.udp.fragmented
    info.sweeps = len(counts)
    info.points_per_sweep = {
        "mean": float(np.mean(counts)),
        "min": int(min(counts)),
        "max": int(max(counts)),
    }
    info.start = float(seconds(starts[0]))
    if len(starts) > 1 and starts[-1] > starts[0]:
        info.duration = (starts[-1] - starts[0]) * 1e-9
        info.rate_hz = (len(starts) - 1) / info.duration
    if meta.imu_profile != "LEGACY":
        info.imu_error = f"IMU profile {meta.imu_profile} is not read (LEGACY only)"
        return info
    stamps = imu_samples(pcap, meta)[0]
    info.imu_samples = len(stamps)
    if len(stamps) > 1 and stamps[-1] > stamps[0]:
        info.imu_rate_hz = (len(stamps) - 1) / ((stamps[-1] - stamps[0]) * 1e-9)
    return info
