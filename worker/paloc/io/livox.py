"""Livox ``CustomMsg`` (livox_ros_driver and livox_ros_driver2) -> ``Scan``.

Livox drivers publish their own message, not a PointCloud2: a header, a ``timebase`` (ns of
the first point) and a list of ``CustomPoint`` with a per-point ``offset_time`` (ns after
``timebase``). The definitions are registered with rosbags' type store, so bags that carry no
definitions (older rosbag2 SQLite files) read too. rosbags would build one Python object per
point (~20 k per message); the points are instead viewed with numpy at their byte layout,
which depends only on the frame_id length, and checked against rosbags on a stream's first
message.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from paloc.errors import InputFileError
from paloc.io.types import Scan

PACKAGES = ("livox_ros_driver", "livox_ros_driver2")
CUSTOM_MSG_TYPES = tuple(f"{p}/msg/CustomMsg" for p in PACKAGES)

CUSTOM_POINT_MSG = """\
uint32 offset_time
float32 x
float32 y
float32 z
uint8 reflectivity
uint8 tag
uint8 line
"""
CUSTOM_MSG_MSG = """\
std_msgs/Header header
uint64 timebase
uint32 point_num
uint8 lidar_id
uint8[3] rsvd
{package}/CustomPoint[] points
"""
#: CustomPoint as serialized: 19 packed bytes (ROS1); CDR aligns each point to 4 (stride 20)
POINT_DTYPE = np.dtype(
    {
        "names": ["offset_time", "x", "y", "z", "reflectivity", "tag", "line"],
        "formats": ["<u4", "<f4", "<f4", "<f4", "u1", "u1", "u1"],
        "offsets": [0, 4, 8, 12, 16, 17, 18],
        "itemsize": 19,
    }
)
#: what ``paloc inspect`` lists as the point fields of a CustomMsg
POINT_FIELDS = [
    {
        "name": n,
        "datatype": POINT_DTYPE.fields[n][0].name,
        "offset": POINT_DTYPE.fields[n][1],
        "count": 1,
    }
    for n in POINT_DTYPE.names
]


def register_livox(typestore: Any) -> None:
    """Add both drivers' CustomMsg/CustomPoint to a rosbags type store (once)."""
    from rosbags.typesys import get_types_from_msg

    types: dict = {}
    for package in PACKAGES:
        if f"{package}/msg/CustomMsg" in typestore.fielddefs:
            continue
        types.update(get_types_from_msg(CUSTOM_POINT_MSG, f"{package}/msg/CustomPoint"))
        types.update(
            get_types_from_msg(CUSTOM_MSG_MSG.format(package=package), f"{package}/msg/CustomMsg")
        )
    if types:
        typestore.register(types)


def is_custom_msg(msgtype: str) -> bool:
    return msgtype in CUSTOM_MSG_TYPES


def _layout(raw: bytes, ros1: bool) -> tuple[int, int, int, int, int, int] | None:
    """(stamp sec, nanosec, timebase, point count, first point byte, stride) or None when the
    bytes cannot be a little-endian CustomMsg."""
    buf = memoryview(raw)
    if ros1:
        if len(buf) < 16:
            return None
        sec, nsec, strlen = np.frombuffer(buf[4:16], "<u4").tolist()
        pos = 16 + strlen  # no alignment in ROS1
        stride = 19
    else:
        if len(buf) < 16 or buf[1] != 1:  # CDR little endian
            return None
        sec, nsec, strlen = np.frombuffer(buf[4:16], "<u4").tolist()
        pos = 4 + (12 + strlen + 7) // 8 * 8  # timebase aligned to 8 from byte 4
        stride = 20
    if pos + 20 > len(buf):
        return None
    timebase = int(np.frombuffer(buf[pos : pos + 8], "<u8")[0])
    count = int(np.frombuffer(buf[pos + 16 : pos + 20], "<u4")[0])
    first = pos + 20
    if count and first + (count - 1) * stride + 19 > len(buf):
        return None
    return sec, nsec, timebase, count, first, stride


def custom_points(raw: bytes, ros1: bool) -> tuple[int, int, np.ndarray] | None:
    """(header stamp ns, timebase ns, (N,) POINT_DTYPE view) of a serialized CustomMsg."""
    layout = _layout(raw, ros1)
    if layout is None:
        return None
    sec, nsec, timebase, count, first, stride = layout
    points = np.ndarray((count,), POINT_DTYPE, buffer=raw, offset=first, strides=(stride,))
    return sec * 1_000_000_000 + nsec, timebase, points


def points_of_message(msg: Any) -> tuple[int, int, np.ndarray]:
    """The same from a deserialized CustomMsg (the slow path and the reference)."""
    pts = np.zeros(len(msg.points), POINT_DTYPE)
    for name in POINT_DTYPE.names:
        pts[name] = [getattr(p, name) for p in msg.points]
    stamp = int(msg.header.stamp.sec) * 1_000_000_000 + int(msg.header.stamp.nanosec)
    return stamp, int(msg.timebase), pts


def same_points(a: tuple[int, int, np.ndarray], b: tuple[int, int, np.ndarray]) -> bool:
    return a[0] == b[0] and a[1] == b[1] and a[2].tobytes() == b[2].tobytes()


def custom_scan(stamp_ns: int, timebase: int, points: np.ndarray, source: str) -> Scan:
    """A ``Scan`` of CustomPoints: times = timebase + offset_time - header stamp (s), so the
    per-point offsets deskew the sweep; NaN and (0, 0, 0) points dropped and counted."""
    xyz = np.stack([points["x"], points["y"], points["z"]], axis=1)
    base = timebase if timebase else stamp_ns  # a few converters leave timebase 0
    times = (points["offset_time"].astype(np.int64) + (base - stamp_ns)) * 1e-9
    if times.size and (times.min() < -1.0 or times.max() > 1.0):
        raise InputFileError(
            source,
            f"Livox offset_time spans {times.min():.3f}..{times.max():.3f} s around the header "
            "stamp (expected within a sweep)",
        )
    finite = np.isfinite(xyz).all(axis=1)
    zero = ~np.any(xyz, axis=1) & finite
    keep = finite & ~zero
    return Scan(
        stamp=stamp_ns // 1_000_000_000 + (stamp_ns % 1_000_000_000) * 1e-9,
        points=xyz[keep],
        times=times[keep],
        intensity=points["reflectivity"][keep].astype(np.float32),
        ring=points["line"][keep].astype(np.uint16),
        dropped=int(keep.size - np.count_nonzero(keep)),
        dropped_zero=int(np.count_nonzero(zero)),
        time_field="offset_time",
    )
