"""Stream LiDAR scans, IMU samples and other messages out of ROS1/ROS2 bags.

One reader (rosbags' ``AnyReader``) for ROS1 ``.bag`` (or a directory of split ones), ROS2
bag directories, ``.db3`` and ``.mcap`` files. Messages are deserialized one at a time, so a
bag is never held in memory; counts and time spans come from the bag index. IMU messages,
hundreds per second, skip per-message deserialization (``imu_messages``) and, in uncompressed
ROS1 bags, the chunks of clouds around them (``ros1_direct``). Any failure of the bag itself
(missing, not a bag, truncated, corrupt) becomes an ``InputFileError``. The format and storage
of a bag are told by ``bag_files``, the summary of what it holds by ``sequence_info``.
"""

from __future__ import annotations

import logging
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from types import TracebackType
from typing import Any

import numpy as np

from paloc.errors import ConfigError, InputFileError
from paloc.io.bag_decompression import bound_ros1_chunks, install_bounded_decompressors
from paloc.io.bag_files import bag_errors, bag_format, bag_storage
from paloc.io.bag_structure import check_bag_structure
from paloc.io.bag_topics import choose_topic, topic_infos
from paloc.io.imu_messages import IMU, imu_block
from paloc.io.imu_samples import tidy_imu
from paloc.io.imu_units import AccUnit
from paloc.io.livox import (
    CUSTOM_MSG_TYPES,
    custom_points,
    custom_scan,
    is_custom_msg,
    points_of_message,
    register_livox,
    same_points,
)
from paloc.io.message_stamps import header_stamp_ns, raw_header_stamp_ns, seconds
from paloc.io.pointcloud2 import decode_pointcloud2
from paloc.io.ros1_direct import ros1_direct_messages
from paloc.io.sequence_info import SequenceInfo, check_sequence, describe_sequence
from paloc.io.stream_health import StreamHealth
from paloc.io.tf_tree import TF_STATIC, Lookup, TfTree
from paloc.io.types import ImuData, Scan, TopicInfo

log = logging.getLogger(__name__)

POINTCLOUD2 = "sensor_msgs/msg/PointCloud2"
LIDAR_TYPES = (POINTCLOUD2, *CUSTOM_MSG_TYPES)
IMU_BLOCK = 4096  # Imu messages parsed per numpy block
RATE_SAMPLE = 20  # intervals used to estimate a topic's rate when the index has no times


def _bag_files(path: Path, fmt: str) -> list[Path]:
    if fmt == "ros1-split":
        return sorted(path.glob("*.bag"))
    if fmt == "ros2-dir":
        return [p for p in path.iterdir() if p.is_file()]
    return [path]


class SequenceReader:
    """Scans, IMU and other messages of one recording.

    ``lidar_topic``/``imu_topic`` override the automatic choice (the PointCloud2 / Imu topic
    with the most messages, preferring raw sensor topics). ``require_lidar=False`` lets a bag
    without any PointCloud2 open (for inspect or external odometry). ``sweep_period`` is only
    used for clouds without per-point time.
    """

    def __init__(
        self,
        path: str | Path,
        lidar_topic: str | None = None,
        imu_topic: str | None = None,
        require_lidar: bool = True,
        sweep_period: float | None = None,
        acc_unit: str = "auto",
    ):
        from rosbags.highlevel import AnyReader
        from rosbags.typesys import Stores, get_typestore

        self.path = Path(path)
        self.format = bag_format(self.path)
        self.is_ros1 = self.format in ("ros1", "ros1-split")
        self.sweep_period = sweep_period
        self.acc_unit_option = acc_unit
        self.acc_unit: AccUnit | None = None  # set by imu()
        self.imu_health: StreamHealth | None = None  # set by imu()
        self.skipped_scans = 0  # scans not after the previous one (clock jumped back)
        self._errors = bag_errors()
        store = Stores.ROS1_NOETIC if self.is_ros1 else Stores.ROS2_HUMBLE
        files = sorted(self.path.glob("*.bag")) if self.format == "ros1-split" else [self.path]
        typestore = get_typestore(store)
        register_livox(typestore)  # for bags that carry no message definitions
        # lengths and counts checked against the file sizes before rosbags trusts them
        chunk_sizes = check_bag_structure(self.path, self.format)
        install_bounded_decompressors()
        self._bytes = sum(p.stat().st_size for p in _bag_files(self.path, self.format))
        with self._guard("corrupt or truncated bag"):
            self._reader = AnyReader(files, default_typestore=typestore)
            self._reader.open()
            if self.is_ros1:
                for sub in self._reader.readers:
                    bound_ros1_chunks(sub, chunk_sizes.get(Path(sub.path), {}))
        try:
            self._topics = topic_infos(self._reader, self.is_ros1)
            self.lidar_topic = self._choose(lidar_topic, LIDAR_TYPES, "lidar_topic", require_lidar)
            self.imu_topic = self._choose(imu_topic, (IMU,), "imu_topic", False)
        except BaseException:
            self.close()
            raise

    # -- lifecycle ------------------------------------------------------------------------
    def __enter__(self) -> SequenceReader:
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        self.close()

    def close(self) -> None:
        reader, self._reader = getattr(self, "_reader", None), None
        if reader is not None and reader.stack is not None:
            reader.close()

    @contextmanager
    def _guard(self, what: str) -> Iterator[None]:
        """Turn the bag libraries' errors into one-line InputFileErrors."""
        try:
            yield
        except self._errors as err:
            detail = str(err).strip().splitlines()[0] if str(err).strip() else type(err).__name__
            hint = ""
            if self.is_ros1 and "index" in detail.lower():
                hint = " (an unindexed ROS1 bag can be repaired with `rosbag reindex`)"
            raise InputFileError(self.path, f"{what}: {detail}{hint}") from None

    # -- topics ---------------------------------------------------------------------------
    def _estimate_rates(self, leading: int = RATE_SAMPLE) -> None:
        """Fill missing rates from the record times of each topic's first messages.

        ROS2 storages index per-topic counts but not per-topic times; reading the first
        ``leading`` + 1 raw messages of a topic is cheap (no deserialization).
        """
        for info in self._topics:
            if info.rate_hz is not None or info.count < 2:
                continue
            conns = self._connections(info.name)
            times = []
            with self._guard(f"cannot read {info.name}"):
                iterator = self._reader.messages(connections=conns)
                for _, t_ns, _ in iterator:
                    times.append(t_ns)
                    if len(times) > leading:
                        break
                iterator.close()
            if len(times) > 1 and times[-1] > times[0]:
                info.rate_hz = (len(times) - 1) / ((times[-1] - times[0]) * 1e-9)
                info.extra["rate_from"] = f"first {len(times)} messages"

    @property
    def topics(self) -> list[TopicInfo]:
        return list(self._topics)

    def _choose(
        self, override: str | None, msgtypes: tuple[str, ...], option: str, required: bool
    ) -> str | None:
        return choose_topic(self.path, self._topics, override, msgtypes, option, required)

    def _connections(self, topic: str) -> list[Any]:
        conns = [c for c in self._reader.connections if c.topic == topic]
        if not conns:
            names = ", ".join(t.name for t in self._topics)
            raise ConfigError("topic", f"topic {topic!r} is not in {self.path}; topics: {names}")
        return conns

    # -- streaming ------------------------------------------------------------------------
    def _raw_bytes(
        self, topic: str, start: float | None = None, stop: float | None = None
    ) -> Iterator[tuple[Any, int, bytes]]:
        """(connection, record time ns, serialized message), in time order."""
        if self._reader is None:
            raise RuntimeError("SequenceReader is closed")
        conns = self._connections(topic)
        start_ns = None if start is None else int(round(start * 1e9))
        stop_ns = None if stop is None else int(round(stop * 1e9))
        with self._guard(f"cannot read {topic}"):
            yield from self._reader.messages(connections=conns, start=start_ns, stop=stop_ns)

    def _raw(
        self, topic: str, start: float | None = None, stop: float | None = None
    ) -> Iterator[tuple[int, Any]]:
        """(record time ns, deserialized message), one at a time, in time order."""
        deserialize = self._reader.deserialize if self._reader is not None else None
        for conn, t_ns, raw in self._raw_bytes(topic, start, stop):
            with self._guard(f"cannot decode a {conn.msgtype} message of {topic}"):
                msg = deserialize(raw, conn.msgtype)
            yield t_ns, msg

    def messages(
        self, topic: str, start: float | None = None, stop: float | None = None
    ) -> Iterator[tuple[float, Any]]:
        """(stamp s, message) of any topic; stamp = header stamp, else record time."""
        for t_ns, msg in self._raw(topic, start, stop):
            yield seconds(header_stamp_ns(msg, t_ns)), msg

    def lidar_msgtype(self, topic: str | None = None) -> str | None:
        topic = topic or self.lidar_topic
        return next((t.msgtype for t in self._topics if t.name == topic), None)

    def scans(
        self, topic: str | None = None, start: float | None = None, stop: float | None = None
    ) -> Iterator[Scan]:
        """Decoded scans of the LiDAR topic with record time in [start, stop) (absolute s)."""
        topic = topic or self.lidar_topic
        if topic is None:
            raise InputFileError(self.path, "no PointCloud2 topic to read scans from")
        source = f"{self.path}:{topic}"
        if is_custom_msg(self.lidar_msgtype(topic) or ""):
            decoded = self._livox_scans(topic, start, stop, source)
        else:
            decoded = (
                decode_pointcloud2(msg, self.sweep_period, source, warn_no_time=i == 0)
                for i, (_, msg) in enumerate(self._raw(topic, start, stop))
            )
        self.skipped_scans = 0
        last = -np.inf
        for scan in decoded:
            if scan.stamp <= last:  # the clock jumped back or a scan repeats: not a new sweep
                self.skipped_scans += 1
                log.warning(
                    "%s: scan stamped %.6f s is not after the previous one (%.6f s); skipped",
                    source,
                    scan.stamp,
                    last,
                )
                continue
            last = scan.stamp
            yield scan

    def _livox_points(self, topic: str, start: float | None, stop: float | None):
        """(header ns, timebase ns, points) of each CustomMsg: numpy views at the byte layout
        once the first message parsed that way equals rosbags' deserialization."""
        fast = None
        for conn, _, raw in self._raw_bytes(topic, start, stop):
            parsed = custom_points(raw, self.is_ros1) if fast is not False else None
            if fast is None or parsed is None:
                with self._guard(f"cannot decode a {conn.msgtype} message of {topic}"):
                    reference = points_of_message(self._reader.deserialize(raw, conn.msgtype))
                if fast is None:
                    fast = parsed is not None and same_points(parsed, reference)
                parsed = reference if not fast or parsed is None else parsed
            yield parsed

    def _livox_scans(
        self, topic: str, start: float | None, stop: float | None, source: str
    ) -> Iterator[Scan]:
        for stamp_ns, timebase, points in self._livox_points(topic, start, stop):
            yield custom_scan(stamp_ns, timebase, points, source)

    def imu(self, topic: str | None = None) -> ImuData:
        """All IMU samples, sorted by header stamp, decoded into preallocated arrays.

        Blocks of raw messages are parsed with numpy at fixed offsets (``imu_block``), each
        block checked against one deserialized message; a block that does not fit is
        deserialized message by message.
        """
        topic = topic or self.imu_topic
        if topic is None:
            log.warning("%s: no sensor_msgs/Imu topic; continuing without IMU", self.path)
            return ImuData.empty()
        # the index's count, but no more than the bag's bytes can hold (an Imu message
        # takes > 300 bytes): a lying count must not allocate; an undercount grows below
        capacity = min(sum(c.msgcount for c in self._connections(topic)), self._bytes // 64 + 1)
        t = np.empty(capacity, dtype=np.int64)
        acc = np.empty((capacity, 3))
        gyr = np.empty((capacity, 3))
        n = 0
        block: list[bytes] = []
        msgtype = IMU

        def flush() -> None:
            nonlocal n, t, acc, gyr, capacity
            if not block:
                return
            with self._guard(f"cannot decode a {msgtype} message of {topic}"):
                parsed = imu_block(block, self.is_ros1, self._reader, msgtype)
            m = len(parsed[0])
            if n + m > capacity:  # the index undercounted; grow
                capacity = 2 * (n + m)
                t, acc, gyr = (np.resize(a, (capacity,) + a.shape[1:]) for a in (t, acc, gyr))
            t[n : n + m], acc[n : n + m], gyr[n : n + m] = parsed
            n += m
            block.clear()

        direct = ros1_direct_messages(self._connections(topic)) if self.is_ros1 else None
        with self._guard(f"cannot read {topic}"):
            for conn, _, raw in direct if direct is not None else self._raw_bytes(topic):
                msgtype = conn.msgtype
                block.append(raw)
                if len(block) == IMU_BLOCK:
                    flush()
        flush()
        imu, self.imu_health, self.acc_unit = tidy_imu(
            self.path, topic, t[:n], acc[:n], gyr[:n], self.acc_unit_option
        )
        return imu

    # -- summary --------------------------------------------------------------------------
    def record_span(self) -> tuple[float, float]:
        """Record time (s) of the first and last message; (0, 0) for a bag without any."""
        reader = self._reader
        if not (reader.connections and reader.message_count > 0):
            return 0.0, 0.0
        return seconds(reader.start_time), seconds(reader.end_time)

    def info(self) -> SequenceInfo:
        """Topics, chosen topics, time span, counts and the LiDAR point layout (one peek)."""
        self._estimate_rates()
        return describe_sequence(self)

    def checks(self, info: SequenceInfo) -> SequenceInfo:
        """Fill in what needs a pass over the stamps: IMU unit and health, LiDAR health, the
        extrinsic in /tf_static."""
        return check_sequence(self, info)

    # -- what a user should know before a run ---------------------------------------------
    def header_stamps(self, topic: str) -> np.ndarray:
        """int64 header stamps (ns) of a topic's messages in record order, read from the bytes
        without deserializing: sec/nanosec are bytes 4..12 in ROS1 (after seq) and in CDR
        (after the encapsulation header) for every message that starts with a Header."""
        with self._guard(f"cannot read {topic}"):
            out = [raw_header_stamp_ns(raw, t_ns) for _, t_ns, raw in self._raw_bytes(topic)]
        return np.asarray(out, dtype=np.int64)

    def storage(self) -> dict:
        """Compression of the bag's chunks or messages and the files it is split into."""
        return bag_storage(self.path, self.format, self._reader)

    def static_tree(self) -> TfTree:
        """The bag's ``/tf_static`` transforms (empty when it has none)."""
        tree = TfTree()
        if any(t.name == TF_STATIC for t in self._topics):
            for _, msg in self.messages(TF_STATIC):
                tree.add_message(msg)
        return tree

    def frame_of(self, topic: str | None) -> str | None:
        """frame_id of a topic's first message."""
        if topic is None:
            return None
        first = next(self._raw(topic), None)
        header = getattr(first[1], "header", None) if first else None
        return None if header is None else str(header.frame_id)

    def extrinsic_from_tf(self) -> Lookup | None:
        """T_imu_lidar from ``/tf_static``, None without it or when the frames are not linked."""
        tree = self.static_tree()
        imu_frame, lidar_frame = self.frame_of(self.imu_topic), self.frame_of(self.lidar_topic)
        if not len(tree) or imu_frame is None or lidar_frame is None:
            return None
        return tree.lookup(imu_frame, lidar_frame)
