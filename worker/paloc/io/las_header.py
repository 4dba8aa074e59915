"""The LAS/LAZ public header block, checked against the file's size before laspy reads it.

laspy trusts the header: it walks as many VLRs as the header declares and allocates the
point array for the declared count, so a 227-byte file declaring 4e9 VLRs or points loops
or allocates gigabytes, and a truncated file is read as far as it goes. Here every count
and offset of the header is checked against the bytes that are actually there: the VLRs
must fit between the header and the point data (walked at most as far as the file goes),
plain point records must fit in the file, and a LAZ file cannot declare more points than
its compressed bytes can hold (identical points compress to ~120 per byte; 1024 is the
bound) nor more than its chunk table's chunks carry.
"""

from __future__ import annotations

import struct
from dataclasses import dataclass
from pathlib import Path

from paloc.errors import InputFileError

PUBLIC_HEADER_MIN = 227  # LAS 1.0-1.2; 1.3 adds 8 bytes, 1.4 adds 148
VLR_HEADER = 54
EVLR_HEADER = 60
LAZ_POINTS_PER_BYTE = 1024  # bound on LAZ compression (measured: ~120 for identical points)
# minimum point record length of each point data format (0-10)
_RECORD_MIN = {0: 20, 1: 28, 2: 26, 3: 34, 4: 57, 5: 63, 6: 30, 7: 36, 8: 38, 9: 59, 10: 67}
_LASZIP_USER = b"laszip encoded"
_LASZIP_RECORD = 22204


def _bad(path: Path, detail: str) -> InputFileError:
    return InputFileError(path, f"truncated or corrupt LAS/LAZ file: {detail}")


@dataclass(frozen=True)
class LasLayout:
    version: tuple[int, int]
    header_size: int
    point_offset: int
    vlr_count: int
    point_format: int
    record_length: int
    point_count: int
    compressed: bool


def check_las_header(path: Path) -> LasLayout:
    """The public header of a LAS/LAZ file, every count checked against the file size;
    InputFileError naming the offending field otherwise."""
    size = path.stat().st_size
    with path.open("rb") as f:
        head = f.read(375)
        if head[:4] != b"LASF":
            raise InputFileError(path, "not a LAS/LAZ file (missing LASF signature)")
        if len(head) < PUBLIC_HEADER_MIN:
            raise _bad(
                path, f"truncated LAS header: {len(head)} bytes, the public header needs 227"
            )
        major, minor = head[24], head[25]
        header_size, point_offset, vlr_count = struct.unpack_from("<HII", head, 94)
        fmt_byte, record_length, legacy_count = struct.unpack_from("<BHI", head, 104)
        if major != 1 or minor > 4:
            raise _bad(path, f"unsupported LAS version {major}.{minor}")
        need_header = {3: 235, 4: 375}.get(minor, PUBLIC_HEADER_MIN)
        if header_size < need_header or header_size > size:
            raise _bad(
                path,
                f"LAS header size {header_size} is invalid (version {major}.{minor} needs "
                f"{need_header}, the file has {size} bytes)",
            )
        if point_offset < header_size or point_offset > size:
            raise _bad(
                path,
                f"LAS offset to point data {point_offset} is not between the end of the "
                f"header ({header_size}) and the end of the file ({size})",
            )
        count = legacy_count
        evlr_start = evlr_count = 0
        if minor >= 4:
            evlr_start, evlr_count, count64 = struct.unpack_from("<QIQ", head, 235)
            count = count64 or legacy_count
        point_format = fmt_byte & 0x3F
        compressed = bool(fmt_byte & 0xC0)
        if point_format not in _RECORD_MIN:
            raise _bad(path, f"LAS point data format {point_format} is not 0-10")
        if record_length < _RECORD_MIN[point_format]:
            raise _bad(
                path,
                f"LAS point data record length {record_length} is shorter than format "
                f"{point_format}'s {_RECORD_MIN[point_format]} bytes",
            )
        room = point_offset - header_size
        if vlr_count * VLR_HEADER > room:
            raise _bad(
                path,
                f"LAS header declares {vlr_count} VLRs, {vlr_count * VLR_HEADER} bytes of "
                f"VLR headers, but only {room} bytes lie before the point data",
            )
        laszip = _walk_vlrs(f, path, header_size, point_offset, vlr_count)
        compressed = compressed or laszip is not None
        if evlr_count:
            _walk_evlrs(f, path, evlr_start, evlr_count, size)
        data_end = evlr_start if evlr_count and evlr_start >= point_offset else size
        data = data_end - point_offset
        if not compressed:
            need = count * record_length
            if need > data:
                raise _bad(
                    path,
                    f"header declares {count} points of {record_length} bytes "
                    f"({need} bytes from offset {point_offset}), the file has {data}",
                )
        else:
            _check_laz(f, path, count, point_offset, data, size, laszip)
    return LasLayout(
        (major, minor),
        header_size,
        point_offset,
        vlr_count,
        point_format,
        record_length,
        count,
        compressed,
    )


def _walk_vlrs(f, path: Path, pos: int, end: int, count: int) -> int | None:
    """Walk the VLRs (each within [header, point data)); the LASzip chunk size if any."""
    chunk_size = None
    for i in range(count):  # count * 54 <= end - pos was checked: bounded by the file size
        f.seek(pos)
        head = f.read(VLR_HEADER)
        if len(head) < VLR_HEADER or pos + VLR_HEADER > end:
            raise _bad(path, f"LAS VLR {i} of {count} at byte {pos} is truncated")
        user = head[2:18].rstrip(b"\0")
        record_id, length = struct.unpack_from("<HH", head, 18)
        body = pos + VLR_HEADER
        if body + length > end:
            raise _bad(
                path,
                f"LAS VLR {i} at byte {pos} declares {length} bytes, past the point data "
                f"offset {end}",
            )
        if user == _LASZIP_USER and record_id == _LASZIP_RECORD:
            vlr = f.read(length)
            chunk_size = struct.unpack_from("<I", vlr, 12)[0] if len(vlr) >= 16 else 0
        pos = body + length
    return chunk_size


def _walk_evlrs(f, path: Path, pos: int, count: int, size: int) -> None:
    if pos > size or count * EVLR_HEADER > size - pos:
        raise _bad(
            path,
            f"LAS header declares {count} extended VLRs from byte {pos}, the file has {size}",
        )
    for i in range(count):
        f.seek(pos)
        head = f.read(EVLR_HEADER)
        if len(head) < EVLR_HEADER:
            raise _bad(path, f"LAS extended VLR {i} at byte {pos} is truncated")
        (length,) = struct.unpack_from("<Q", head, 20)
        pos += EVLR_HEADER + length
        if pos > size:
            raise _bad(
                path, f"LAS extended VLR {i} declares {length} bytes, past the end of the file"
            )


def _check_laz(
    f, path: Path, count: int, offset: int, data: int, size: int, chunk_size: int | None
) -> None:
    if count > LAZ_POINTS_PER_BYTE * max(data, 0):
        raise _bad(
            path,
            f"LAZ header declares {count} points, more than {data} bytes of compressed point "
            f"data can hold (at most {LAZ_POINTS_PER_BYTE} per byte)",
        )
    if not count:
        return
    f.seek(offset)
    raw = f.read(8)
    if len(raw) < 8:
        raise _bad(path, f"no LAZ chunk table offset at byte {offset}")
    (table,) = struct.unpack("<q", raw)
    if table == -1:  # written without seeking back: the table offset is at the end
        return
    if table < offset + 8 or table + 8 > size:
        raise _bad(path, f"LAZ chunk table offset {table} lies outside the file ({size} bytes)")
    f.seek(table)
    _version, chunks = struct.unpack("<II", f.read(8))
    if chunks > table - offset:
        raise _bad(
            path, f"LAZ chunk table declares {chunks} chunks in {table - offset} bytes of data"
        )
    if chunk_size and chunk_size != 0xFFFFFFFF and count > chunks * chunk_size:
        raise _bad(
            path,
            f"LAZ header declares {count} points, its {chunks} chunks of {chunk_size} "
            f"hold at most {chunks * chunk_size}",
        )
