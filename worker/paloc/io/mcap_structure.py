"""The record structure of an MCAP file, walked and bounded by the file's size.

Every top-level record from the leading to the trailing magic is checked: its length within
the file, chunk and chunk index sizes consistent, the statistics' message counts within what
the bytes can hold, the footer's summary offsets inside the file (``bag_structure``).
"""

from __future__ import annotations

import struct
from pathlib import Path
from typing import BinaryIO

from paloc.errors import InputFileError
from paloc.io.bag_decompression import CHUNK_LIMIT
from paloc.io.bag_files import corrupt_bag

MCAP_MAGIC = b"\x89MCAP0\r\n"


def check_mcap(path: Path) -> None:
    """Walk an MCAP file's top-level records: every length within the file, chunk sizes
    and chunk index offsets consistent, the footer's summary offsets inside the file."""
    size = path.stat().st_size
    with path.open("rb") as f:
        if f.read(8) != MCAP_MAGIC:
            return  # rosbags names the bad magic
        f.seek(max(size - 8, 0))
        if size < 16 + 9 or f.read(8) != MCAP_MAGIC:
            raise InputFileError(path, "corrupt or truncated bag: MCAP file end magic is missing")
        end = size - 8
        pos = 8
        room = size  # bytes messages can take: the file's and every chunk's uncompressed ones
        while pos < end:  # every record takes at least 9 bytes: bounded by the file size
            f.seek(pos)
            head = f.read(9)
            if len(head) < 9:
                raise corrupt_bag(path, f"MCAP record at byte {pos} is cut")
            op, length = struct.unpack("<BQ", head)
            body = pos + 9
            if body + length > end:
                raise corrupt_bag(
                    path,
                    f"MCAP record 0x{op:02x} at byte {pos} declares {length} bytes, past the "
                    f"end of the data ({end})",
                )
            if op == 0x06:
                room += _mcap_chunk(f, path, pos, length)
            elif op == 0x0B:
                _mcap_statistics(f, path, pos, length, room)
            elif op == 0x08:
                _mcap_chunk_index(f, path, pos, length, end)
            elif op == 0x02:
                summary, offsets = struct.unpack("<QQ", f.read(16))
                if summary > pos or offsets > pos:
                    raise corrupt_bag(
                        path,
                        f"MCAP footer's summary offsets {summary}/{offsets} lie past the footer "
                        f"at byte {pos}",
                    )
            pos = body + length


def _mcap_string(f: BinaryIO, room: int) -> tuple[str, int]:
    if room < 4:
        return "", -1
    (n,) = struct.unpack("<I", f.read(4))
    if n > room - 4:
        return "", -1
    return f.read(n).decode("latin-1"), n + 4


def _mcap_chunk(f: BinaryIO, path: Path, pos: int, length: int) -> int:
    if length < 40:
        raise corrupt_bag(
            path, f"MCAP chunk at byte {pos} has {length} bytes, less than its header"
        )
    _start, _end, unpacked, _crc = struct.unpack("<QQQI", f.read(28))
    compression, used = _mcap_string(f, length - 28)
    if used < 0 or 28 + used + 8 > length:
        raise corrupt_bag(path, f"MCAP chunk at byte {pos}: compression name past the record")
    (packed,) = struct.unpack("<Q", f.read(8))
    room = length - 28 - used - 8
    if packed > room:
        raise corrupt_bag(
            path, f"MCAP chunk at byte {pos} declares {packed} compressed bytes, {room} are there"
        )
    _check_unpacked(path, pos, compression, packed, unpacked)
    return unpacked


MCAP_MESSAGE_MIN = 31  # opcode, length, channel, sequence, two times: a message's least bytes


def _mcap_statistics(f: BinaryIO, path: Path, pos: int, length: int, room: int) -> None:
    """The statistics' message counts (what rosbags takes as each topic's count) against
    the bytes the messages could take."""
    raw = f.read(min(length, 46))
    if len(raw) < 46:
        raise corrupt_bag(path, f"MCAP statistics at byte {pos} have {length} bytes")
    (count,) = struct.unpack_from("<Q", raw)
    (map_len,) = struct.unpack_from("<I", raw, 42)
    most = room // MCAP_MESSAGE_MIN
    if count > most or 46 + map_len > length:
        raise corrupt_bag(
            path,
            f"MCAP statistics at byte {pos} declare {count} messages, the file can hold "
            f"at most {most}",
        )
    for channel, n in struct.iter_unpack("<HQ", f.read(map_len - map_len % 10)):
        if n > count:
            raise corrupt_bag(
                path,
                f"MCAP statistics at byte {pos} declare {n} messages on channel {channel}, "
                f"more than the {count} of the file",
            )


def _check_unpacked(path: Path, pos: int, compression: str, packed: int, unpacked: int) -> None:
    if compression == "" and unpacked != packed:
        raise corrupt_bag(
            path,
            f"MCAP chunk at byte {pos}: uncompressed chunk of {packed} bytes declares {unpacked}",
        )
    if unpacked > CHUNK_LIMIT:
        raise corrupt_bag(
            path,
            f"MCAP chunk at byte {pos} declares {unpacked} uncompressed bytes "
            f"(limit {CHUNK_LIMIT})",
        )


def _mcap_chunk_index(f: BinaryIO, path: Path, pos: int, length: int, end: int) -> None:
    raw = f.read(min(length, 36))
    if len(raw) < 36:
        raise corrupt_bag(path, f"MCAP chunk index at byte {pos} has {length} bytes")
    _s, _e, start, chunk_length, offsets = struct.unpack("<QQQQI", raw)
    if start + chunk_length > end or 36 + offsets + 8 > length:
        raise corrupt_bag(
            path,
            f"MCAP chunk index at byte {pos} points at {chunk_length} bytes from byte {start}, "
            f"past the data ({end} bytes)",
        )
    f.seek(pos + 9 + 36 + offsets + 8)
    compression, used = _mcap_string(f, length - 36 - offsets - 8)
    if used < 0 or 36 + offsets + 8 + used + 16 > length:
        raise corrupt_bag(path, f"MCAP chunk index at byte {pos}: fields past the record")
    packed, unpacked = struct.unpack("<QQ", f.read(16))
    if packed > chunk_length:
        raise corrupt_bag(
            path,
            f"MCAP chunk index at byte {pos} declares {packed} compressed bytes in a chunk of "
            f"{chunk_length}",
        )
    _check_unpacked(path, start, compression, packed, unpacked)
