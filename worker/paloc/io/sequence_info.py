"""What a bag holds and what a user should know about it before a run.

``paloc inspect``, the service's upload inspection and the engine's configuration all ask
the same questions of a recording: its topics and time span, which topics a run would use,
the LiDAR point layout and time convention, the storage, and (with a pass over the stamps)
the IMU unit, the health of both streams and the extrinsic in ``/tf_static``. This module
answers them from an open ``SequenceReader`` into one ``SequenceInfo``.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field
from typing import TYPE_CHECKING, Any

from paloc.errors import InputFileError
from paloc.io.livox import POINT_FIELDS, is_custom_msg
from paloc.io.pointcloud2 import (
    DATATYPE_NAMES,
    cloud_time_convention,
    cloud_view,
    is_constant,
    relative_times,
)
from paloc.io.stream_health import stream_health
from paloc.io.tf_tree import TF_STATIC
from paloc.io.types import TopicInfo

if TYPE_CHECKING:
    from paloc.io.bag_reader import SequenceReader


@dataclass
class SequenceInfo:
    """What ``paloc inspect`` shows and a run needs to be configured."""

    path: str
    format: str  # "ros1", "ros1-split", "ros2-dir", "mcap" or "sqlite"
    start: float  # s, first message (record time)
    end: float  # s, last message
    topics: list[TopicInfo]
    lidar_topic: str | None
    imu_topic: str | None
    scan_count: int
    imu_count: int
    point_fields: list[dict] = field(default_factory=list)  # name, datatype, offset, count
    time_field: str | None = None
    time_convention: str | None = None
    points_per_scan: int | None = None
    organized: bool | None = None
    frame_id: str | None = None
    storage: dict = field(default_factory=dict)  # compression of chunks/messages, files
    first_scans: dict = field(default_factory=dict)  # NaN / (0, 0, 0) share of the first scans
    # filled by ``check_sequence`` (a pass over the stamps; what inspect reports)
    imu_frame: str | None = None
    imu_unit: dict | None = None
    lidar_health: dict | None = None
    imu_health: dict | None = None
    extrinsic: dict | None = None
    time_offset: dict | None = None

    @property
    def duration(self) -> float:
        return max(0.0, self.end - self.start)

    def to_dict(self) -> dict:
        out = asdict(self)
        out["duration"] = self.duration
        return out


def describe_sequence(reader: SequenceReader) -> SequenceInfo:
    """Topics, chosen topics, time span, counts and the LiDAR point layout (one peek)."""
    counts = {t.name: t.count for t in reader.topics}
    start, end = reader.record_span()
    info = SequenceInfo(
        path=str(reader.path),
        format=reader.format,
        start=start,
        end=end,
        topics=reader.topics,
        lidar_topic=reader.lidar_topic,
        imu_topic=reader.imu_topic,
        scan_count=counts.get(reader.lidar_topic, 0) if reader.lidar_topic else 0,
        imu_count=counts.get(reader.imu_topic, 0) if reader.imu_topic else 0,
    )
    if reader.lidar_topic is not None and info.scan_count:
        if is_custom_msg(reader.lidar_msgtype() or ""):
            _livox_layout(reader, info)
        else:
            _pointcloud2_layout(reader, info)
        info.first_scans = first_scan_shares(reader)
    info.storage = reader.storage()
    return info


def _first_message(reader: SequenceReader, problem: str) -> Any:
    """The first deserialized message of the LiDAR topic; a corrupt bag if there is none."""
    first = next(reader.messages(reader.lidar_topic), None)
    if first is None:
        raise InputFileError(reader.path, problem)
    return first[1]


def _pointcloud2_layout(reader: SequenceReader, info: SequenceInfo) -> None:
    """The point fields and time convention of a PointCloud2 stream, from its first message."""
    msg = _first_message(
        reader,
        f"corrupt bag: the index lists {info.scan_count} messages on "
        f"{reader.lidar_topic} but none can be read",
    )
    cloud = cloud_view(msg, source=f"{reader.path}:{reader.lidar_topic}")
    info.point_fields = [
        {
            "name": f.name,
            "datatype": DATATYPE_NAMES.get(int(f.datatype), str(f.datatype)),
            "offset": int(f.offset),
            "count": int(f.count),
        }
        for f in msg.fields
    ]
    stamp = int(msg.header.stamp.sec) + int(msg.header.stamp.nanosec) * 1e-9
    conv = cloud_time_convention(cloud, stamp)
    info.time_field = conv.field
    info.time_convention = conv.label
    if conv.field is not None and is_constant(
        relative_times(cloud[conv.field], conv, msg.header.stamp.sec, msg.header.stamp.nanosec)
    ):
        info.time_convention += " - constant in the first scan: times made uniform"
    info.points_per_scan = int(msg.height) * int(msg.width)
    info.organized = int(msg.height) > 1
    info.frame_id = str(msg.header.frame_id)


def _livox_layout(reader: SequenceReader, info: SequenceInfo) -> None:
    """The point layout of a Livox CustomMsg stream, from its first message."""
    msg = _first_message(reader, f"corrupt bag: no readable message on {reader.lidar_topic}")
    info.point_fields = [dict(f) for f in POINT_FIELDS]
    info.time_field = "offset_time"
    info.time_convention = "offset_time: relative ns (after timebase)"
    info.points_per_scan = len(msg.points)
    info.organized = False
    info.frame_id = str(msg.header.frame_id)


def first_scan_shares(reader: SequenceReader, scans: int = 5) -> dict:
    """Share of NaN/inf and of (0, 0, 0) points in the first ``scans`` scans."""
    total = nan = zero = used = 0
    for scan in reader.scans():
        total += len(scan) + scan.dropped
        zero += scan.dropped_zero
        nan += scan.dropped - scan.dropped_zero
        used += 1
        if used == scans:
            break
    return {
        "scans": used,
        "points": total,
        "nan_share": nan / total if total else 0.0,
        "zero_share": zero / total if total else 0.0,
    }


def check_sequence(reader: SequenceReader, info: SequenceInfo) -> SequenceInfo:
    """Fill in what needs a pass over the stamps: IMU unit and health, LiDAR health, the
    extrinsic in /tf_static."""
    if reader.lidar_topic is not None:
        info.lidar_health = stream_health(reader.header_stamps(reader.lidar_topic)).to_dict()
    if reader.imu_topic is not None:
        reader.imu()
        info.imu_frame = reader.frame_of(reader.imu_topic)
        info.imu_unit = {**reader.acc_unit.to_dict(), "label": reader.acc_unit.label}
        info.imu_health = reader.imu_health.to_dict()
    found = reader.extrinsic_from_tf()
    if found is not None:
        info.extrinsic = {
            "source": f"{TF_STATIC} ({found.label})",
            "T_imu_lidar": found.T.tolist(),
        }
    else:
        info.extrinsic = {"source": None, "T_imu_lidar": None}
    return info
