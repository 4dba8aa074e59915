"""The header of a ROS2 ``.db3`` (SQLite) bag, checked against the file's size."""

from __future__ import annotations

import struct
from pathlib import Path

from paloc.io.bag_files import corrupt_bag


def check_sqlite(path: Path) -> None:
    """The SQLite header of a ``.db3``: a valid page size, and the page count it declares
    within the file."""
    size = path.stat().st_size
    with path.open("rb") as f:
        head = f.read(100)
    if len(head) < 100:
        raise corrupt_bag(path, f"SQLite file of {len(head)} bytes, the header needs 100")
    (page,) = struct.unpack_from(">H", head, 16)
    page = 65536 if page == 1 else page
    if page < 512 or page & (page - 1):
        raise corrupt_bag(path, f"SQLite page size {page} is not a power of two from 512")
    change, pages = struct.unpack_from(">II", head, 24)
    (valid_for,) = struct.unpack_from(">I", head, 92)
    if change == valid_for and pages and pages * page > size:
        raise corrupt_bag(
            path,
            f"SQLite header declares {pages} pages of {page} bytes ({pages * page} bytes), "
            f"the file has {size}",
        )
