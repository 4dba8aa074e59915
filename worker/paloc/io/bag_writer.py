"""Write ROS1 ``.bag`` and ROS2 (MCAP or SQLite) bags with standard message types only.

Used by the simulator and the tests, so that every sequence the project produces can be read
by ROS tools and by ``SequenceReader`` alike. ROS1 goes to one ``.bag`` file; ``mcap`` and
``sqlite`` go to a ROS2 bag directory ``path/`` holding ``metadata.yaml`` and
``<name>.mcap`` / ``<name>.db3``.
"""

from __future__ import annotations

import shutil
import struct
from pathlib import Path
from types import TracebackType
from typing import Any

import numpy as np
from rosbags.typesys import Stores, get_typestore
from rosbags.typesys.base import Nodetype

from paloc.errors import ConfigError
from paloc.io.imu_messages import IMU, imu_offsets
from paloc.io.livox import register_livox
from paloc.io.pointcloud2 import pointcloud2_message

FORMATS = ("ros1", "mcap", "sqlite")
_SUFFIX_FORMAT = {".bag": "ros1", ".mcap": "mcap", ".db3": "sqlite"}
_NUMERIC = {
    "bool": np.bool_,
    "int8": np.int8,
    "uint8": np.uint8,
    "byte": np.uint8,
    "char": np.uint8,
    "int16": np.int16,
    "uint16": np.uint16,
    "int32": np.int32,
    "uint32": np.uint32,
    "int64": np.int64,
    "uint64": np.uint64,
    "float32": np.float32,
    "float64": np.float64,
}
_TIME_TYPES = ("builtin_interfaces/msg/Time", "builtin_interfaces/msg/Duration")


def format_of(path: str | Path) -> str:
    """Bag format implied by a path's suffix (``.bag`` ros1, ``.mcap``, ``.db3`` sqlite)."""
    fmt = _SUFFIX_FORMAT.get(Path(path).suffix.lower())
    if fmt is None:
        raise ConfigError("format", f"cannot tell the bag format of {path}; give one of {FORMATS}")
    return fmt


class BagWriter:
    """Context manager: ``with BagWriter(path, "mcap") as w: w.write_imu(...)``.

    ``fmt`` is ``ros1``, ``mcap`` or ``sqlite`` (default: from the suffix). An existing
    ``path`` is an error unless ``overwrite``. ``compression``: ``lz4``/``bz2`` chunks for
    ros1, ``zstd`` per message for ROS2. Stamps are int nanoseconds; each message is
    recorded at its header stamp.
    """

    def __init__(
        self,
        path: str | Path,
        fmt: str | None = None,
        overwrite: bool = False,
        compression: str | None = None,
    ):
        self.path = Path(path)
        self.fmt = fmt or format_of(self.path)
        if self.fmt not in FORMATS:
            raise ConfigError(
                "format", f"unknown bag format {self.fmt!r}; expected one of {FORMATS}"
            )
        if self.path.exists():
            if not overwrite:
                raise ConfigError("output", f"{self.path} exists already")
            if self.path.is_dir():
                shutil.rmtree(self.path)
            else:
                self.path.unlink()
        self.is_ros1 = self.fmt == "ros1"
        allowed = ("lz4", "bz2") if self.is_ros1 else ("zstd",)
        if compression is not None and compression not in allowed:
            raise ConfigError(
                "compression", f"{compression!r} is not one of {allowed} for {self.fmt} bags"
            )
        self.compression = compression
        self.typestore = get_typestore(Stores.ROS1_NOETIC if self.is_ros1 else Stores.ROS2_HUMBLE)
        register_livox(self.typestore)  # Livox CustomMsg, as livox_ros_driver(2) publish it
        if "tf2_msgs/msg/TFMessage" not in self.typestore.fielddefs:  # the Noetic store lacks it
            from rosbags.typesys import get_types_from_msg

            self.typestore.register(
                get_types_from_msg(
                    "geometry_msgs/TransformStamped[] transforms", "tf2_msgs/msg/TFMessage"
                )
            )
        self._serialize = (
            self.typestore.serialize_ros1 if self.is_ros1 else self.typestore.serialize_cdr
        )
        self._writer: Any = None
        self._connections: dict[tuple[str, str], Any] = {}
        self._seq: dict[str, int] = {}
        self._imu_templates: dict[tuple, tuple[bytes, tuple[int, int, int, int]]] = {}

    # -- lifecycle -------------------------------------------------------------------------
    def __enter__(self) -> BagWriter:
        if self.is_ros1:
            from rosbags.rosbag1 import Writer

            self._writer = Writer(self.path)
            if self.compression:
                self._writer.set_compression(Writer.CompressionFormat[self.compression.upper()])
        else:
            from rosbags.rosbag2 import CompressionFormat, CompressionMode, StoragePlugin, Writer

            plugin = StoragePlugin.MCAP if self.fmt == "mcap" else StoragePlugin.SQLITE3
            self._writer = Writer(self.path, version=8, storage_plugin=plugin)
            if self.compression:
                self._writer.set_compression(CompressionMode.MESSAGE, CompressionFormat.ZSTD)
        self._writer.__enter__()
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        writer, self._writer = self._writer, None
        if writer is not None:
            writer.__exit__(exc_type, exc, tb)

    # -- message construction ----------------------------------------------------------------
    def header(self, stamp_ns: int, frame_id: str, topic: str = "") -> Any:
        """std_msgs/Header for this format (ROS1 headers carry a per-topic seq)."""
        types = self.typestore.types
        stamp = types["builtin_interfaces/msg/Time"](
            sec=int(stamp_ns) // 1_000_000_000, nanosec=int(stamp_ns) % 1_000_000_000
        )
        if self.is_ros1:
            seq = self._seq.get(topic, 0)
            self._seq[topic] = seq + 1
            return types["std_msgs/msg/Header"](seq=seq, stamp=stamp, frame_id=frame_id)
        return types["std_msgs/msg/Header"](stamp=stamp, frame_id=frame_id)

    def _fields(self, msgtype: str) -> list:
        """(name, description) of a standard type's fields; ConfigError if not standard."""
        if msgtype not in self.typestore.fielddefs:
            raise ConfigError("msgtype", f"unknown message type {msgtype!r} (standard types only)")
        return self.typestore.fielddefs[msgtype][1]

    def build(self, msgtype: str, values: dict | None = None) -> Any:
        """A message of ``msgtype`` from a (nested) dict; missing fields get zero defaults.

        Time/Duration fields also accept int nanoseconds.
        """
        values = dict(values or {})
        fields = self._fields(msgtype)
        names = {name for name, _ in fields}
        if unknown := set(values) - names:
            raise ConfigError("msg", f"{msgtype} has no field(s) {sorted(unknown)}")
        kwargs = {name: self._value(desc, values.get(name)) for name, desc in fields}
        return self.typestore.types[msgtype](**kwargs)

    def _value(self, desc: tuple, value: Any) -> Any:
        kind, detail = desc
        if kind == Nodetype.BASE:
            typ = detail[0]
            if typ == "string":
                return "" if value is None else str(value)
            return _NUMERIC[typ](0 if value is None else value).item()
        if kind == Nodetype.NAME:
            if value is None or isinstance(value, dict):
                return self.build(detail, value)
            if detail in _TIME_TYPES and isinstance(value, int | np.integer):
                ns = int(value)
                return self.typestore.types[detail](
                    sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000
                )
            return value
        (sub_kind, sub_detail), length = detail
        if sub_kind == Nodetype.BASE and sub_detail[0] in _NUMERIC:
            dtype = _NUMERIC[sub_detail[0]]
            if value is None:
                return np.zeros(length if kind == Nodetype.ARRAY else 0, dtype=dtype)
            return np.asarray(value, dtype=dtype).reshape(-1)
        items = [] if value is None else list(value)
        if kind == Nodetype.ARRAY and value is None:
            items = [None] * length
        return [self._value((sub_kind, sub_detail), v) for v in items]

    # -- writing ---------------------------------------------------------------------------
    def _connection(self, topic: str, msgtype: str) -> Any:
        key = (topic, msgtype)
        if key not in self._connections:
            if self._writer is None:
                raise RuntimeError("BagWriter is not open; use it as a context manager")
            self._connections[key] = self._writer.add_connection(
                topic, msgtype, typestore=self.typestore
            )
        return self._connections[key]

    def write(
        self,
        topic: str,
        msgtype: str,
        stamp_ns: int,
        msg: Any,
        frame_id: str = "",
        record_ns: int | None = None,
    ) -> None:
        """Write any standard message: a message object of ``self.typestore`` or a dict.

        A dict without ``header`` gets one from ``stamp_ns``/``frame_id`` if the type has one.
        ``record_ns``: the record (arrival) time, default the stamp.
        """
        fields = self._fields(msgtype)
        if isinstance(msg, dict):
            msg = dict(msg)
            has_header = any(name == "header" for name, _ in fields)
            if has_header and "header" not in msg:
                msg["header"] = self.header(stamp_ns, frame_id, topic)
            msg = self.build(msgtype, msg)
        conn = self._connection(topic, msgtype)
        record = int(stamp_ns if record_ns is None else record_ns)
        self._writer.write(conn, record, self._serialize(msg, msgtype))

    def write_pointcloud2(
        self,
        topic: str,
        stamp_ns: int,
        frame_id: str,
        cloud: np.ndarray,
        record_ns: int | None = None,
    ) -> None:
        """sensor_msgs/PointCloud2 from a structured array, (H, W) organized or (N,)."""
        header = self.header(stamp_ns, frame_id, topic)
        msg = pointcloud2_message(self.typestore.types, cloud, header)
        self.write(topic, "sensor_msgs/msg/PointCloud2", stamp_ns, msg, record_ns=record_ns)

    def write_imu(
        self,
        topic: str,
        stamp_ns: int,
        frame_id: str,
        acc: np.ndarray,
        gyr: np.ndarray,
        acc_cov: np.ndarray | None = None,
        gyr_cov: np.ndarray | None = None,
    ) -> None:
        """sensor_msgs/Imu without orientation (orientation_covariance[0] = -1, as REP 145).

        ``acc_cov``/``gyr_cov``: 3x3 (or 9) covariances, default zeros (unknown). The message
        is a serialized template with stamp, seq and vectors packed in (see ``_imu_template``).
        """
        template, (stamp_at, _, gyr_at, acc_at) = self._imu_template(frame_id, acc_cov, gyr_cov)
        buf = bytearray(template)
        stamp_ns = int(stamp_ns)
        struct.pack_into("<II", buf, stamp_at, stamp_ns // 1_000_000_000, stamp_ns % 1_000_000_000)
        struct.pack_into("<3d", buf, gyr_at, *map(float, gyr))
        struct.pack_into("<3d", buf, acc_at, *map(float, acc))
        if self.is_ros1:  # header seq, counted per topic
            seq = self._seq.get(topic, 0)
            struct.pack_into("<I", buf, 0, seq)
            self._seq[topic] = seq + 1
        self._writer.write(self._connection(topic, IMU), stamp_ns, bytes(buf))

    def write_imu_batch(
        self,
        topic: str,
        stamps_ns: np.ndarray,
        frame_id: str,
        acc: np.ndarray,
        gyr: np.ndarray,
        acc_cov: np.ndarray | None = None,
        gyr_cov: np.ndarray | None = None,
    ) -> None:
        """Many Imu samples: ``stamps_ns`` (M,) int, ``acc``/``gyr`` (M, 3); as ``write_imu``
        with the fields of all messages written into copies of the template at once."""
        stamps = np.asarray(stamps_ns, dtype=np.int64).reshape(-1)
        acc = np.asarray(acc, dtype=np.float64).reshape(-1, 3)
        gyr = np.asarray(gyr, dtype=np.float64).reshape(-1, 3)
        if not (len(stamps) == len(acc) == len(gyr)):
            raise ValueError(f"stamps {len(stamps)}, acc {len(acc)}, gyr {len(gyr)} differ")
        if not len(stamps):
            return
        template, (stamp_at, _, gyr_at, acc_at) = self._imu_template(frame_id, acc_cov, gyr_cov)
        rows = np.tile(np.frombuffer(template, np.uint8), (len(stamps), 1))
        words = np.stack([stamps // 1_000_000_000, stamps % 1_000_000_000], axis=1)
        rows[:, stamp_at : stamp_at + 8] = words.astype("<u4").view(np.uint8)
        rows[:, gyr_at : gyr_at + 24] = gyr.astype("<f8").view(np.uint8)
        rows[:, acc_at : acc_at + 24] = acc.astype("<f8").view(np.uint8)
        if self.is_ros1:
            seq0 = self._seq.get(topic, 0)
            seqs = (seq0 + np.arange(len(stamps))).astype("<u4")
            rows[:, 0:4] = seqs[:, None].view(np.uint8)
            self._seq[topic] = seq0 + len(stamps)
        conn = self._connection(topic, IMU)
        for stamp, row in zip(stamps.tolist(), rows, strict=True):
            self._writer.write(conn, stamp, row.tobytes())

    def _imu_template(
        self, frame_id: str, acc_cov: np.ndarray | None, gyr_cov: np.ndarray | None
    ) -> tuple[bytes, tuple[int, int, int, int]]:
        """A zero-stamp Imu serialized by rosbags and the byte offsets of its variable fields
        (``imu_messages.imu_offsets``, which the reader parses them back from), per frame id
        and covariances."""
        covs = tuple(
            np.zeros(9) if c is None else np.asarray(c, dtype=np.float64).reshape(9)
            for c in (gyr_cov, acc_cov)
        )
        key = (frame_id, covs[0].tobytes(), covs[1].tobytes())
        if key not in self._imu_templates:
            types = self.typestore.types
            vec = types["geometry_msgs/msg/Vector3"]
            ocov = np.zeros(9)
            ocov[0] = -1.0
            stamp = types["builtin_interfaces/msg/Time"](sec=0, nanosec=0)
            fields = {"seq": 0} if self.is_ros1 else {}
            msg = types[IMU](
                header=types["std_msgs/msg/Header"](stamp=stamp, frame_id=frame_id, **fields),
                orientation=types["geometry_msgs/msg/Quaternion"](x=0.0, y=0.0, z=0.0, w=1.0),
                orientation_covariance=ocov,
                angular_velocity=vec(x=0.0, y=0.0, z=0.0),
                angular_velocity_covariance=covs[0],
                linear_acceleration=vec(x=0.0, y=0.0, z=0.0),
                linear_acceleration_covariance=covs[1],
            )
            template = bytes(self._serialize(msg, IMU))
            offsets = imu_offsets(np.frombuffer(template, np.uint8), self.is_ros1)
            if offsets is None:  # pragma: no cover - rosbags writes little-endian CDR
                raise RuntimeError("unexpected Imu serialization")
            self._imu_templates[key] = (template, offsets)
        return self._imu_templates[key]
