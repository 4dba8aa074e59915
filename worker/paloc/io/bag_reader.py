"""Stream LiDAR scans, IMU samples and other messages out of ROS1/ROS2 bags.

One reader (rosbags' ``AnyReader``) for ROS1 ``.bag`` (or a directory of split ones), ROS2
bag directories, ``.db3`` and ``.mcap`` files. Messages are deserialized one at a time, so a
bag is never held in memory; counts and time spans come from the bag index. IMU messages,
hundreds per second, skip per-message deserialization (``imu_block``) and, in uncompressed
ROS1 bags, the chunks of clouds around them (``ros1_direct_messages``). Any failure of the
bag itself (missing, not a bag, truncated, corrupt) becomes an ``InputFileError``.
"""

from __future__ import annotations

import logging
import sqlite3
import struct
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import asdict, dataclass, field
from pathlib import Path
from types import TracebackType
from typing import Any

import numpy as np

from paloc.errors import ConfigError, InputFileError
from paloc.io.imu_units import AccUnit, detect_acc_unit
from paloc.io.livox import (
    CUSTOM_MSG_TYPES,
    POINT_FIELDS,
    custom_points,
    custom_scan,
    is_custom_msg,
    points_of_message,
    register_livox,
    same_points,
)
from paloc.io.pointcloud2 import (
    DATATYPE_NAMES,
    cloud_time_convention,
    cloud_view,
    decode_pointcloud2,
    is_constant,
    relative_times,
)
from paloc.io.stream_health import StreamHealth, stream_health
from paloc.io.tf_tree import TF_STATIC, Lookup, TfTree
from paloc.io.types import ImuData, Scan, TopicInfo

log = logging.getLogger(__name__)

POINTCLOUD2 = "sensor_msgs/msg/PointCloud2"
LIDAR_TYPES = (POINTCLOUD2, *CUSTOM_MSG_TYPES)
IMU = "sensor_msgs/msg/Imu"
_MAGIC = {"ros1": b"#ROSBAG V2.0\n", "mcap": b"\x89MCAP0\r\n", "sqlite": b"SQLite format 3\x00"}
IMU_BLOCK = 4096  # Imu messages parsed per numpy block
RATE_SAMPLE = 20  # intervals used to estimate a topic's rate when the index has no times
# words in topic names of clouds that are outputs of some processing, not the raw sensor
_PROCESSED = ("deskew", "registered", "map", "filtered", "downsampl", "local", "global", "undist")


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
    # filled by ``SequenceReader.checks`` (a pass over the stamps; what inspect reports)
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


def _bag_errors() -> tuple[type[BaseException], ...]:
    """Exceptions the bag libraries raise on files that are not (complete) bags."""
    from rosbags.highlevel import AnyReaderError
    from rosbags.rosbag1 import ReaderError as Reader1Error
    from rosbags.rosbag2 import ReaderError as Reader2Error
    from rosbags.serde import SerdeError

    errors: list[type[BaseException]] = [
        AnyReaderError,
        Reader1Error,
        Reader2Error,
        SerdeError,
        OSError,
        EOFError,
        struct.error,
        sqlite3.DatabaseError,
        UnicodeDecodeError,
        OverflowError,  # a corrupt record length...
        MemoryError,  # ...or one that asks for terabytes
        AssertionError,  # rosbags' own consistency checks (index vs record)
    ]
    try:
        import apsw  # rosbags' sqlite3 storage

        errors.append(apsw.Error)
    except ImportError:  # pragma: no cover
        pass
    try:
        from mcap.exceptions import McapError

        errors.append(McapError)
    except ImportError:  # pragma: no cover - mcap is a dependency
        pass
    try:
        from backports.zstd import ZstdError

        errors.append(ZstdError)
    except ImportError:  # pragma: no cover
        pass
    return tuple(errors)


def _check_magic(path: Path, fmt: str) -> None:
    if path.stat().st_size == 0:
        raise InputFileError(path, "empty file")
    with path.open("rb") as f:
        head = f.read(16)
    magic = _MAGIC["ros1" if fmt == "ros1-split" else fmt]
    if not head.startswith(magic):
        raise InputFileError(path, f"not a {fmt} bag (the file does not start with {magic!r})")


def bag_format(path: Path) -> str:
    """ros1 / ros1-split / ros2-dir / mcap / sqlite, from the path; error if it cannot be a
    bag. A directory of ``.bag`` files (``rosbag record --split``) is ``ros1-split``."""
    if not path.exists():
        raise InputFileError(path, "no such file or directory")
    if path.is_dir():
        if (path / "metadata.yaml").is_file():
            return "ros2-dir"
        if any(path.glob("*.bag")):
            for part in sorted(path.glob("*.bag")):
                _check_magic(part, "ros1")
            return "ros1-split"
        inner = sorted(p.name for p in path.iterdir() if p.suffix in (".mcap", ".db3"))
        hint = f"; pass the storage file itself, e.g. {inner[0]}" if inner else ""
        raise InputFileError(
            path, f"directory is not a ROS2 bag (no metadata.yaml) nor holds .bag files{hint}"
        )
    fmt = {".bag": "ros1", ".mcap": "mcap", ".db3": "sqlite"}.get(path.suffix.lower())
    if fmt is None:
        raise InputFileError(
            path, "not a bag (expected a .bag, .mcap or .db3 file or a ROS2 bag directory)"
        )
    _check_magic(path, fmt)
    return fmt


def seconds(ns: Any) -> Any:
    """int (or int64 array) nanoseconds -> float64 seconds, correctly rounded.

    ``ns * 1e-9`` rounds twice at epoch times (ns -> float has 256 ns steps); splitting off
    whole seconds gives the float nearest to the stamp, the same as parsing "%d.%09d" text
    (TUM files) and as ``Scan.stamp``, so that equal stamps compare equal.
    """
    return ns // 1_000_000_000 + (ns % 1_000_000_000) * 1e-9


def _stamp_ns(msg: Any, fallback_ns: int) -> int:
    header = getattr(msg, "header", None)
    if header is None:
        return fallback_ns
    return int(header.stamp.sec) * 1_000_000_000 + int(header.stamp.nanosec)


def _ros1_record_op(header: bytes) -> int:
    """The ``op`` field of a ROS1 record header (fields are ``<u32 len>name=value``)."""
    pos = 0
    while pos + 4 <= len(header):
        (size,) = struct.unpack_from("<I", header, pos)
        field = header[pos + 4 : pos + 4 + size]
        if field.startswith(b"op="):
            return field[3]
        pos += 4 + size
    raise struct.error("ROS1 record header without op")


def ros1_direct_messages(conns: list[Any]) -> Iterator[tuple[Any, int, bytes]] | None:
    """(connection, time ns, raw) of ROS1 connections read at their index offsets.

    rosbags loads each whole chunk a message is in; for a small-message topic that shares
    chunks with 6 MB clouds (the IMU), that is a pass over the bag. With uncompressed
    chunks (``rosbag record``'s default) each message can be read alone. Returns None when
    a chunk is compressed.
    """
    from rosbags.rosbag1.reader import decompressors

    plain = decompressors["none"]
    entries = []
    for conn in conns:
        owner = conn.owner
        for entry in owner.indexes.get(conn.id, ()):
            chunk = owner.chunks[entry.chunk_pos]
            if chunk.decompressor is not plain:
                return None
            entries.append((entry.time, chunk.datapos + entry.offset, conn))
    entries.sort(key=lambda e: (e[0], id(e[2].owner), e[1]))

    def generate() -> Iterator[tuple[Any, int, bytes]]:
        files: dict[int, Any] = {}
        try:
            for t_ns, pos, conn in entries:
                f = files.get(id(conn.owner))
                if f is None:
                    f = files[id(conn.owner)] = conn.owner.path.open("rb")
                f.seek(pos)
                while True:  # connection records may precede the message in the chunk
                    (hlen,) = struct.unpack("<I", f.read(4))
                    op = _ros1_record_op(f.read(hlen))
                    (dlen,) = struct.unpack("<I", f.read(4))
                    if op == 0x02:
                        yield conn, t_ns, f.read(dlen)
                        break
                    if op != 0x07:
                        raise struct.error(f"record op {op} where a message was indexed")
                    f.seek(dlen, 1)
        finally:
            for f in files.values():
                f.close()

    return generate()


def imu_offsets(first: np.ndarray, ros1: bool) -> tuple[int, int, int, int] | None:
    """(stamp, frame_id length, angular_velocity, linear_acceleration) byte offsets of a
    serialized sensor_msgs/Imu, which depend only on its frame_id length; None for
    big-endian CDR.

    ROS1: seq, sec, nsec, strlen, chars, then unaligned float64s. CDR: a 4-byte encapsulation
    header, sec, nanosec, strlen, chars with NUL, then float64s aligned to 8 from byte 4.
    After the header: orientation (32 B), its covariance (72), angular_velocity (24),
    its covariance (72), linear_acceleration.
    """
    if len(first) < 16 or (not ros1 and first[1] != 1):
        return None
    chars = int(first[12:16].view("<u4")[0])
    body = 16 + chars if ros1 else 4 + (12 + chars + 7) // 8 * 8
    return 4, 12, body + 104, body + 200


def _imu_row_matches(msg: Any, stamp: int, acc: np.ndarray, gyr: np.ndarray) -> bool:
    la, av = msg.linear_acceleration, msg.angular_velocity
    return (
        stamp == _stamp_ns(msg, -1)
        and acc.tolist() == [la.x, la.y, la.z]
        and gyr.tolist() == [av.x, av.y, av.z]
    )


def imu_block(
    raws: list[bytes], ros1: bool, reader: Any, msgtype: str
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(stamps ns, acc, gyr) of serialized Imu messages.

    Vectorised when all have one length and frame_id length and the first one parses the same
    as rosbags' deserializer; otherwise each message is deserialized.
    """
    first = np.frombuffer(raws[0], np.uint8)
    offsets = imu_offsets(first, ros1) if msgtype == IMU else None
    if offsets is not None and all(len(r) == len(first) for r in raws):
        buf = np.frombuffer(b"".join(raws), np.uint8).reshape(len(raws), len(first))
        stamp, strlen, gyr_at, acc_at = offsets
        if acc_at + 24 <= buf.shape[1] and np.all(
            buf[:, strlen : strlen + 4] == first[strlen : strlen + 4]
        ):
            secs = np.ascontiguousarray(buf[:, stamp : stamp + 8]).view("<u4").astype(np.int64)
            stamps = secs[:, 0] * 1_000_000_000 + secs[:, 1]
            gyr = np.ascontiguousarray(buf[:, gyr_at : gyr_at + 24]).view("<f8")
            acc = np.ascontiguousarray(buf[:, acc_at : acc_at + 24]).view("<f8")
            if all(
                _imu_row_matches(reader.deserialize(raws[i], msgtype), stamps[i], acc[i], gyr[i])
                for i in (0, len(raws) - 1)
            ):
                return stamps, acc, gyr
    stamps = np.empty(len(raws), np.int64)
    acc, gyr = np.empty((len(raws), 3)), np.empty((len(raws), 3))
    for i, raw in enumerate(raws):
        msg = reader.deserialize(raw, msgtype)
        la, av = msg.linear_acceleration, msg.angular_velocity
        stamps[i] = _stamp_ns(msg, 0)
        acc[i] = (la.x, la.y, la.z)
        gyr[i] = (av.x, av.y, av.z)
    return stamps, acc, gyr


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
        self._errors = _bag_errors()
        store = Stores.ROS1_NOETIC if self.is_ros1 else Stores.ROS2_HUMBLE
        files = sorted(self.path.glob("*.bag")) if self.format == "ros1-split" else [self.path]
        typestore = get_typestore(store)
        register_livox(typestore)  # for bags that carry no message definitions
        with self._guard("corrupt or truncated bag"):
            self._reader = AnyReader(files, default_typestore=typestore)
            self._reader.open()
        try:
            self._topics = self._topic_infos()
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
    def _topic_infos(self) -> list[TopicInfo]:
        """Topics with counts from the index; rates only where the index has every time."""
        reader = self._reader
        by_topic: dict[str, list[Any]] = {}
        for conn in reader.connections:
            by_topic.setdefault(conn.topic, []).append(conn)
        out = []
        for topic, conns in sorted(by_topic.items()):
            count = sum(c.msgcount for c in conns)
            rate = None
            if self.is_ros1 and count > 1:  # a ROS1 index has every message's time
                times = [e.time for c in conns for e in c.owner.indexes.get(c.id, ())]
                span = (max(times) - min(times)) * 1e-9
                rate = (count - 1) / span if span > 0 else None
            extra = {"rate_from": "index" if rate else None, "connections": len(conns)}
            out.append(TopicInfo(topic, conns[0].msgtype, count, rate, extra))
        return out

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
        candidates = [t for t in self._topics if t.msgtype in msgtypes]
        listing = ", ".join(f"{t.name} ({t.msgtype})" for t in self._topics) or "none"
        wanted = " or ".join(msgtypes)
        if override is not None:
            match = next((t for t in self._topics if t.name == override), None)
            if match is None:
                raise ConfigError(
                    option, f"topic {override!r} is not in {self.path}; topics: {listing}"
                )
            if match.msgtype not in msgtypes:
                raise ConfigError(
                    option, f"topic {override!r} has type {match.msgtype}, expected {wanted}"
                )
            return override
        if not candidates:
            if required:
                nor = " (nor a Livox CustomMsg)" if len(msgtypes) > 1 else ""
                raise InputFileError(self.path, f"no {msgtypes[0]} topic{nor}; topics: {listing}")
            return None

        def score(t: TopicInfo) -> tuple:
            raw = not any(w in t.name.lower() for w in _PROCESSED)
            return (raw, t.count, t.name)

        best = max(candidates, key=score)
        if len(candidates) > 1:
            log.info(
                "%s: several %s topics (%s); using %s (override with --%s)",
                self.path,
                wanted,
                ", ".join(t.name for t in candidates),
                best.name,
                option.replace("_", "-"),
            )
        return best.name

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
            yield seconds(_stamp_ns(msg, t_ns)), msg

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
        capacity = sum(c.msgcount for c in self._connections(topic))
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
        t, acc, gyr = t[:n], acc[:n], gyr[:n]
        self.imu_health = stream_health(t)
        if not self.imu_health.clean:
            log.warning("%s: %s: %s", self.path, topic, self.imu_health.label)
        if n > 1 and np.any(np.diff(t) < 0):
            log.warning("%s: %s stamps are not monotonic; sorting them", self.path, topic)
            order = np.argsort(t, kind="stable")
            t, acc, gyr = t[order], acc[order], gyr[order]
        if n > 1 and np.any(np.diff(t) == 0):  # one sample per instant (the first recorded)
            unique = np.concatenate([[True], np.diff(t) != 0])
            t, acc, gyr = t[unique], acc[unique], gyr[unique]
        self.acc_unit = detect_acc_unit(acc, gyr, self.acc_unit_option)
        if self.acc_unit.unit == "g":
            log.warning("%s: %s acceleration is in %s", self.path, topic, self.acc_unit.label)
            acc = acc * self.acc_unit.scale
        elif self.acc_unit.unit == "unknown":
            log.warning("%s: %s acceleration unit %s", self.path, topic, self.acc_unit.label)
        return ImuData(seconds(t), acc, gyr)

    # -- summary --------------------------------------------------------------------------
    def info(self) -> SequenceInfo:
        """Topics, chosen topics, time span, counts and the LiDAR point layout (one peek)."""
        reader = self._reader
        self._estimate_rates()
        counts = {t.name: t.count for t in self._topics}
        has_msgs = bool(reader.connections) and reader.message_count > 0
        info = SequenceInfo(
            path=str(self.path),
            format=self.format,
            start=seconds(reader.start_time) if has_msgs else 0.0,
            end=seconds(reader.end_time) if has_msgs else 0.0,
            topics=self.topics,
            lidar_topic=self.lidar_topic,
            imu_topic=self.imu_topic,
            scan_count=counts.get(self.lidar_topic, 0) if self.lidar_topic else 0,
            imu_count=counts.get(self.imu_topic, 0) if self.imu_topic else 0,
        )
        if (
            self.lidar_topic is not None
            and info.scan_count
            and is_custom_msg(self.lidar_msgtype() or "")
        ):
            self._livox_info(info)
        elif self.lidar_topic is not None and info.scan_count:
            first = next(self._raw(self.lidar_topic), None)
            if first is None:
                raise InputFileError(
                    self.path,
                    f"corrupt bag: the index lists {info.scan_count} messages on "
                    f"{self.lidar_topic} but none can be read",
                )
            msg = first[1]
            cloud = cloud_view(msg, source=f"{self.path}:{self.lidar_topic}")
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
                relative_times(
                    cloud[conv.field], conv, msg.header.stamp.sec, msg.header.stamp.nanosec
                )
            ):
                info.time_convention += " - constant in the first scan: times made uniform"
            info.points_per_scan = int(msg.height) * int(msg.width)
            info.organized = int(msg.height) > 1
            info.frame_id = str(msg.header.frame_id)
        if self.lidar_topic is not None and info.scan_count:
            info.first_scans = self.first_scan_shares()
        info.storage = self.storage()
        return info

    def _livox_info(self, info: SequenceInfo) -> None:
        """The point layout of a Livox CustomMsg stream, from its first message."""
        first = next(self._raw(self.lidar_topic), None)
        if first is None:
            raise InputFileError(
                self.path, f"corrupt bag: no readable message on {self.lidar_topic}"
            )
        msg = first[1]
        info.point_fields = [dict(f) for f in POINT_FIELDS]
        info.time_field = "offset_time"
        info.time_convention = "offset_time: relative ns (after timebase)"
        info.points_per_scan = len(msg.points)
        info.organized = False
        info.frame_id = str(msg.header.frame_id)

    # -- what a user should know before a run ---------------------------------------------
    def header_stamps(self, topic: str) -> np.ndarray:
        """int64 header stamps (ns) of a topic's messages in record order, read from the bytes
        without deserializing: sec/nanosec are bytes 4..12 in ROS1 (after seq) and in CDR
        (after the encapsulation header) for every message that starts with a Header."""
        out = []
        with self._guard(f"cannot read {topic}"):
            for _, t_ns, raw in self._raw_bytes(topic):
                head = bytes(raw[:12])
                if len(head) < 12:
                    out.append(t_ns)
                    continue
                sec, nsec = struct.unpack_from("<II", head, 4)
                out.append(sec * 1_000_000_000 + nsec)
        return np.asarray(out, dtype=np.int64)

    def storage(self) -> dict:
        """Compression of the bag's chunks or messages and the files it is split into."""
        out: dict[str, Any] = {"files": [], "compression": []}
        kinds: set[str] = set()
        if self.is_ros1:
            readers = self._reader.readers
            from rosbags.rosbag1.reader import decompressors

            names = {id(fn): name for name, fn in decompressors.items()}
            for sub in readers:
                out["files"].append(sub.path.name)
                kinds |= {names.get(id(c.decompressor), "?") for c in sub.chunks.values()}
        else:
            paths = [self.path]
            if self.format == "ros2-dir":
                import yaml

                meta = yaml.safe_load((self.path / "metadata.yaml").read_text())
                meta = meta["rosbag2_bagfile_information"]
                paths = [self.path / Path(p).name for p in meta["relative_file_paths"]]
                mode = str(meta.get("compression_mode") or "").lower()
                if mode and mode != "none":
                    kinds.add(f"{meta.get('compression_format')} per {mode}")
            out["files"] = [p.name for p in paths]
            for p in paths:
                if p.suffix == ".mcap":
                    kinds |= _mcap_chunk_compression(p)
        out["compression"] = sorted(k or "none" for k in kinds) or ["none"]
        return out

    def first_scan_shares(self, scans: int = 5) -> dict:
        """Share of NaN/inf and of (0, 0, 0) points in the first ``scans`` scans."""
        total = nan = zero = used = 0
        for scan in self.scans():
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

    def checks(self, info: SequenceInfo) -> SequenceInfo:
        """Fill in what needs a pass over the stamps: IMU unit and health, LiDAR health, the
        extrinsic in /tf_static."""
        if self.lidar_topic is not None:
            info.lidar_health = stream_health(self.header_stamps(self.lidar_topic)).to_dict()
        if self.imu_topic is not None:
            self.imu()
            info.imu_frame = self.frame_of(self.imu_topic)
            info.imu_unit = {**self.acc_unit.to_dict(), "label": self.acc_unit.label}
            info.imu_health = self.imu_health.to_dict()
        found = self.extrinsic_from_tf()
        if found is not None:
            info.extrinsic = {
                "source": f"{TF_STATIC} ({found.label})",
                "T_imu_lidar": found.T.tolist(),
            }
        else:
            info.extrinsic = {"source": None, "T_imu_lidar": None}
        return info


def _mcap_chunk_compression(path: Path) -> set[str]:
    """Chunk compressions listed in an MCAP file's summary (empty if it has none)."""
    from mcap.reader import make_reader

    try:
        with path.open("rb") as f:
            summary = make_reader(f).get_summary()
    except Exception:  # noqa: BLE001 - a file the bag reader opened; no summary is not an error
        return set()
    return {c.compression or "none" for c in summary.chunk_indexes} if summary else set()
