"""E57 maps, read by pye57 after the file header is checked against the file.

libE57 prints a multi-line debug dump on a bad file and trusts each scan's declared point
count (``read_scan`` allocates for it and leaves the points past the data uninitialised), so
the 48-byte file header is checked first, each scan's count is bounded by the file's size,
and the records the reader actually read are counted.
"""

from __future__ import annotations

import struct
from pathlib import Path
from typing import Any

import numpy as np

from paloc.errors import InputFileError
from paloc.io.library_errors import first_line

E57_PAGE = 1024
E57_POINTS_PER_BYTE = 8  # a point takes at least one bit (x, y, z bit-packed)


class _Delegate:
    def __init__(self, inner: Any):
        self._inner = inner

    def __getattr__(self, name: str) -> Any:
        return getattr(self._inner, name)


class _CountedReads(_Delegate):
    """A pye57 scan header whose point reader counts the records it actually read (pye57's
    ``read_scan`` ignores that count)."""

    read = 0

    @property
    def points(self) -> Any:
        return _CountedNode(self._inner.points, self)


class _CountedNode(_Delegate):
    def __init__(self, inner: Any, counter: _CountedReads):
        super().__init__(inner)
        self._counter = counter

    def reader(self, buffers: Any) -> Any:
        return _CountedReader(self._inner.reader(buffers), self._counter)


class _CountedReader(_CountedNode):
    def read(self, *args: Any) -> int:
        n = int(self._inner.read(*args))
        self._counter.read += n
        return n


def read_e57(path: Path) -> np.ndarray:
    """The cartesian points of every scan, each moved by its scan pose (one frame)."""
    import pye57

    size = check_e57_header(path)  # first: libE57 prints a debug dump on bad files
    try:
        e57 = pye57.E57(str(path))
    except Exception as err:  # libE57 raises its own exception types only
        raise InputFileError(path, f"not a readable E57 file: {first_line(err)}") from None
    try:
        parts = []
        for i in range(e57.scan_count):
            try:
                count = int(e57.get_header(i).point_count)
            except Exception as err:  # noqa: BLE001 - libE57's own exception types
                raise InputFileError(path, f"not a readable E57 file: {first_line(err)}") from None
            if count > E57_POINTS_PER_BYTE * size:  # read_scan allocates for the count
                raise InputFileError(
                    path,
                    f"corrupt E57: scan {i} declares {count} points, more than the file's "
                    f"{size} bytes can hold",
                )
            header = e57.get_header(i)
            counted = _CountedReads(header)
            e57.get_header = lambda _i, counted=counted: counted  # read_scan's reads, counted
            try:
                with np.errstate(invalid="ignore"):  # NaN rows are dropped and counted later
                    data = e57.read_scan(i, ignore_missing_fields=True, transform=True)
            except Exception as err:  # noqa: BLE001 - libE57's own exception types
                raise InputFileError(path, f"corrupt E57 scan {i}: {first_line(err)}") from None
            finally:
                del e57.get_header
            if counted.read < count:  # pye57 leaves the points past the data uninitialised
                raise InputFileError(
                    path,
                    f"truncated E57: scan {i} declares {count} points, its data holds "
                    f"{counted.read}",
                )
            parts.append(
                np.column_stack([data["cartesianX"], data["cartesianY"], data["cartesianZ"]])
            )
    finally:
        e57.close()
    return np.concatenate(parts).astype(np.float64) if parts else np.zeros((0, 3))


def check_e57_header(path: Path) -> int:
    """The 48-byte E57 file header against the file: its physical length, the XML section
    and the page size; the file size."""
    size = path.stat().st_size
    with path.open("rb") as f:
        head = f.read(48)
    if head[:8] != b"ASTM-E57":
        raise InputFileError(path, "not an E57 file (missing ASTM-E57 signature)")
    if len(head) < 48:
        raise InputFileError(path, f"truncated E57: {len(head)} bytes, the header needs 48")
    major, _minor, length, xml_offset, xml_length, page = struct.unpack_from("<IIQQQQ", head, 8)
    if major != 1 or page != E57_PAGE:
        raise InputFileError(path, f"not a readable E57 file: version {major}, page size {page}")
    if length != size:
        raise InputFileError(
            path, f"truncated or corrupt E57: header declares {length} bytes, the file has {size}"
        )
    # each 1024-byte page carries 1020 bytes of content and a CRC
    if xml_offset >= size or xml_offset + xml_length * E57_PAGE // (E57_PAGE - 4) > size + E57_PAGE:
        raise InputFileError(
            path,
            f"corrupt E57: XML section of {xml_length} bytes at byte {xml_offset} lies past the "
            f"end of the file ({size} bytes)",
        )
    return size
