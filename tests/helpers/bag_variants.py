"""Bags laid out the way other recorders write them, for tests and benchmarks of the reader.

- ``McapChunkWriter``: one ``.mcap`` file written with the ``mcap`` library itself (the writer
  of Foxglove tools and of rosbag2's MCAP plugin), chunks compressed with zstd or lz4, ROS2
  schemas (``ros2msg``) and CDR messages: no ``metadata.yaml``, as files converted or recorded
  outside rosbag2 usually come.
- ``join_split_ros2``: several single-file ROS2 bags (each written by rosbags) gathered into
  one directory as ``ros2 bag record --max-bag-size/--max-bag-duration`` leaves it:
  ``NAME/NAME_0.mcap``, ``NAME_1.mcap``, ... and one ``metadata.yaml`` listing every file.
"""

from __future__ import annotations

import shutil
from pathlib import Path
from types import TracebackType
from typing import Any

import yaml
from rosbags.typesys import Stores, get_typestore

from paloc.errors import ConfigError
from paloc.io.livox import register_livox
from paloc.io.pointcloud2 import pointcloud2_message

MCAP_COMPRESSIONS = ("zstd", "lz4", "none")


class McapChunkWriter:
    """``with McapChunkWriter(path, "lz4") as w: w.write(topic, msgtype, stamp_ns, msg)``;
    ``msg`` is a message of ``w.typestore`` (Humble, plus the Livox types)."""

    def __init__(self, path: str | Path, compression: str = "zstd", chunk_size: int = 1 << 20):
        if compression not in MCAP_COMPRESSIONS:
            raise ConfigError("compression", f"{compression!r} is not one of {MCAP_COMPRESSIONS}")
        self.path = Path(path)
        self.compression = compression
        self.chunk_size = chunk_size
        self.typestore = get_typestore(Stores.ROS2_HUMBLE)
        register_livox(self.typestore)
        self._file: Any = None
        self._writer: Any = None
        self._channels: dict[tuple[str, str], int] = {}
        self._schemas: dict[str, int] = {}

    def __enter__(self) -> McapChunkWriter:
        from mcap.writer import CompressionType, Writer

        self._file = self.path.open("wb")
        kind = CompressionType[self.compression.upper()]
        self._writer = Writer(self._file, chunk_size=self.chunk_size, compression=kind)
        self._writer.start(profile="ros2", library="paloc-test")
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        self._writer.finish()
        self._file.close()

    def _channel(self, topic: str, msgtype: str) -> int:
        key = (topic, msgtype)
        if key not in self._channels:
            if msgtype not in self._schemas:
                text, _ = self.typestore.generate_msgdef(msgtype, ros_version=2)
                self._schemas[msgtype] = self._writer.register_schema(
                    msgtype, "ros2msg", text.encode()
                )
            self._channels[key] = self._writer.register_channel(
                topic, "cdr", self._schemas[msgtype]
            )
        return self._channels[key]

    def write(self, topic: str, msgtype: str, stamp_ns: int, msg: Any) -> None:
        data = bytes(self.typestore.serialize_cdr(msg, msgtype))
        self._writer.add_message(self._channel(topic, msgtype), int(stamp_ns), data, int(stamp_ns))

    def write_pointcloud2(self, topic: str, stamp_ns: int, frame_id: str, cloud: Any) -> None:
        """A structured array as a PointCloud2 (ROS2 header), as drivers publish it."""
        types = self.typestore.types
        stamp = types["builtin_interfaces/msg/Time"](
            sec=int(stamp_ns) // 1_000_000_000, nanosec=int(stamp_ns) % 1_000_000_000
        )
        header = types["std_msgs/msg/Header"](stamp=stamp, frame_id=frame_id)
        msg = pointcloud2_message(types, cloud, header)
        self.write(topic, "sensor_msgs/msg/PointCloud2", stamp_ns, msg)

    def write_raw(self, topic: str, msgtype: str, stamp_ns: int, data: bytes) -> None:
        """An already CDR-serialized message."""
        self._writer.add_message(self._channel(topic, msgtype), int(stamp_ns), data, int(stamp_ns))


def join_split_ros2(parts: list[Path], out: Path) -> Path:
    """Move single-file ROS2 bags ``parts`` (in time order) into the split bag ``out``."""
    out.mkdir()
    files, topics, paths = [], {}, []
    for i, part in enumerate(parts):
        meta = yaml.safe_load((part / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
        (storage,) = meta["relative_file_paths"]
        name = f"{out.name}_{i}{Path(storage).suffix}"
        shutil.move(part / storage, out / name)
        shutil.rmtree(part)
        paths.append(name)
        entry = dict(meta["files"][0], path=name)
        files.append(entry)
        for t in meta["topics_with_message_count"]:
            known = topics.setdefault(t["topic_metadata"]["name"], dict(t, message_count=0))
            known["message_count"] += t["message_count"]
        if i == 0:
            merged = meta
    start = min(f["starting_time"]["nanoseconds_since_epoch"] for f in files)
    end = max(
        f["starting_time"]["nanoseconds_since_epoch"] + f["duration"]["nanoseconds"] for f in files
    )
    merged.update(
        relative_file_paths=paths,
        files=files,
        topics_with_message_count=list(topics.values()),
        message_count=sum(f["message_count"] for f in files),
        starting_time={"nanoseconds_since_epoch": start},
        duration={"nanoseconds": end - start},
    )
    (out / "metadata.yaml").write_text(yaml.safe_dump({"rosbag2_bagfile_information": merged}))
    return out
