"""The record structure of a bag file, checked against its size before rosbags opens it.

rosbags trusts the lengths and counts a bag declares: it loops over the connection and
chunk counts of a ROS1 bag header, reads as many bytes as a record length says (Python
allocates the whole length before reading) and decompresses a chunk to whatever size it
expands to. A cut or hostile file of a few kB could so loop for minutes or ask for
gigabytes. Here the structure is walked first, every length bounded by the bytes that are
actually there (so every loop is bounded by the file size, not by a declared count):

- ROS1: the bag header, the index records at ``index_pos`` (connections, chunk infos), and
  each chunk's header and index data records;
- MCAP: every top-level record from the leading to the trailing magic, chunk and chunk
  index sizes, the footer's summary offsets;
- SQLite (ROS2 ``.db3``): the database header's page size and page count.

One module per format (``ros1_structure``, ``mcap_structure``, ``sqlite_structure``); this
one checks each file of a bag with its format's. Decompression is bounded apart
(``bag_decompression``).
"""

from __future__ import annotations

import struct
from pathlib import Path

from paloc.io.bag_files import corrupt_bag
from paloc.io.mcap_structure import check_mcap
from paloc.io.ros1_structure import check_ros1
from paloc.io.sqlite_structure import check_sqlite


def check_bag_structure(path: Path, fmt: str) -> dict[Path, dict[int, int]]:
    """Check each file of a bag of format ``fmt``; ROS1 chunk sizes by file."""
    try:
        return _check_bag_structure(path, fmt)
    except (struct.error, OSError, UnicodeDecodeError) as err:  # a record cut mid-field
        raise corrupt_bag(path, f"unreadable record structure ({err})") from None


def _check_bag_structure(path: Path, fmt: str) -> dict[Path, dict[int, int]]:
    out: dict[Path, dict[int, int]] = {}
    if fmt in ("ros1", "ros1-split"):
        for part in sorted(path.glob("*.bag")) if fmt == "ros1-split" else [path]:
            out[part] = check_ros1(part)
    elif fmt == "mcap":
        check_mcap(path)
    elif fmt == "sqlite":
        check_sqlite(path)
    elif fmt == "ros2-dir":
        for part in sorted(path.iterdir()):
            if part.suffix == ".mcap":
                check_mcap(part)
            elif part.suffix == ".db3":
                check_sqlite(part)
    return out
