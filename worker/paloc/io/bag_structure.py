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

A chunk's uncompressed size must be at most ``CHUNK_LIMIT``, and decompression is bounded:
``bound_ros1_chunks`` gives each compressed ROS1 chunk a decompressor that stops at the size
its header declares, and ``install_bounded_decompressors`` does the same for MCAP chunks
and ROS2 per-message zstd, so a chunk that expands hugely is refused, not unpacked.
"""

from __future__ import annotations

import bz2
import struct
from collections.abc import Callable
from pathlib import Path
from typing import Any, BinaryIO

from paloc.errors import InputFileError

CHUNK_LIMIT = 1 << 29  # 512 MiB: the most one chunk or message may decompress to
ROS1_MAGIC = b"#ROSBAG V2.0\n"
MCAP_MAGIC = b"\x89MCAP0\r\n"
_OP_MSG, _OP_BAG, _OP_IDX, _OP_CHUNK, _OP_CHUNK_INFO, _OP_CONN = 2, 3, 4, 5, 6, 7


class DecompressionLimitError(Exception):
    """Compressed data that expands past the size its header declares, or is cut."""


# -- bounded decompression --------------------------------------------------------------
def _decompressor(kind: str) -> Callable[[], Any]:
    if kind == "bz2":
        return bz2.BZ2Decompressor
    if kind == "lz4":
        import lz4.frame

        return lz4.frame.LZ4FrameDecompressor
    try:
        from compression import zstd  # Python 3.14
    except ImportError:
        from backports import zstd
    return zstd.ZstdDecompressor


def bounded_decompress(kind: str, data: bytes, limit: int) -> bytes:
    """``data`` (bz2 / lz4 / zstd, one or more frames) decompressed, refused as soon as the
    output would pass ``limit`` bytes."""
    make = _decompressor(kind)
    out: list[bytes] = []
    total = 0
    rest = bytes(data)
    while rest:
        d = make()
        try:
            part = d.decompress(rest, max_length=limit - total + 1)
        except Exception as err:  # noqa: BLE001 - each library has its own error type
            raise DecompressionLimitError(f"corrupt {kind} data: {err}") from None
        total += len(part)
        out.append(part)
        if total > limit:
            raise DecompressionLimitError(
                f"{kind} data of {len(data)} bytes expands past {limit} bytes, "
                "the size its header declares"
            )
        if not d.eof:
            raise DecompressionLimitError(f"{kind} data of {len(data)} bytes is cut short")
        rest = d.unused_data
    return b"".join(out)


class BoundedDecompressor:
    """A ROS1 chunk decompressor that stops at the chunk's declared size."""

    def __init__(self, compression: str, limit: int):
        self.compression = compression  # what ``bag_files.bag_storage`` reports
        self.limit = limit

    def __call__(self, data: bytes) -> bytes:
        return bounded_decompress(self.compression, data, self.limit)


class _BoundedZstd:
    """rosbags' zstd module as ``rosbag2.reader`` uses it, with a bounded ``decompress``."""

    def __init__(self, module: Any):
        self._module = module

    def __getattr__(self, name: str) -> Any:
        return getattr(self._module, name)

    def decompress(self, data: bytes) -> bytes:
        declared = zstd_content_size(data)
        if declared is not None and declared > CHUNK_LIMIT:
            raise DecompressionLimitError(
                f"zstd message declares {declared} bytes (limit {CHUNK_LIMIT})"
            )
        # rosbag2 compresses each message in one frame, which declares its size
        return bounded_decompress("zstd", data, CHUNK_LIMIT if declared is None else declared)


def zstd_content_size(data: bytes) -> int | None:
    """The content size a zstd frame's header declares (RFC 8878 3.1.1.1), None without."""
    if len(data) < 5 or data[:4] != b"\x28\xb5\x2f\xfd":
        return None
    descriptor = data[4]
    fcs, single, dict_flag = descriptor >> 6, (descriptor >> 5) & 1, descriptor & 3
    size = {0: 1 if single else 0, 1: 2, 2: 4, 3: 8}[fcs]
    if size == 0:
        return None
    at = 5 + (0 if single else 1) + (0, 1, 2, 4)[dict_flag]
    field = data[at : at + size]
    if len(field) < size:
        return None
    value = int.from_bytes(field, "little")
    return value + 256 if size == 2 else value


def install_bounded_decompressors() -> None:
    """MCAP chunks decompress to at most their declared uncompressed size, ROS2 per-message
    zstd to at most ``CHUNK_LIMIT``. Idempotent."""
    from rosbags.rosbag2 import reader as rosbag2_reader
    from rosbags.rosbag2 import storage_mcap

    def mcap(kind: str) -> Callable[[bytes, int], bytes]:
        def run(data: bytes, size: int) -> bytes:
            return bounded_decompress(kind, data, min(size, CHUNK_LIMIT))

        run.bounded = True  # type: ignore[attr-defined]
        return run

    if not getattr(storage_mcap.DECOMPRESSORS.get("zstd"), "bounded", False):
        storage_mcap.DECOMPRESSORS["zstd"] = mcap("zstd")
        storage_mcap.DECOMPRESSORS["lz4"] = mcap("lz4")
    if not isinstance(rosbag2_reader.zstd, _BoundedZstd):
        rosbag2_reader.zstd = _BoundedZstd(rosbag2_reader.zstd)


def bound_ros1_chunks(reader: Any, sizes: dict[int, int]) -> None:
    """Give each compressed chunk of an opened rosbags ROS1 reader a decompressor bounded
    by the uncompressed size its chunk header declares (``sizes``, from ``check_ros1``)."""
    from rosbags.rosbag1.reader import decompressors

    names = {id(fn): name for name, fn in decompressors.items()}
    for pos, chunk in list(reader.chunks.items()):
        name = names.get(id(chunk.decompressor))
        if name in ("bz2", "lz4"):
            limit = sizes.get(pos, CHUNK_LIMIT)
            reader.chunks[pos] = chunk._replace(decompressor=BoundedDecompressor(name, limit))


# -- ROS1 -------------------------------------------------------------------------------
def _bad(path: Path, detail: str) -> InputFileError:
    return InputFileError(path, f"corrupt or truncated bag: {detail}")


def _fields(raw: bytes) -> dict[str, bytes]:
    out: dict[str, bytes] = {}
    pos = 0
    while pos + 4 <= len(raw):
        (size,) = struct.unpack_from("<I", raw, pos)
        field = raw[pos + 4 : pos + 4 + size]
        name, sep, value = field.partition(b"=")
        if sep:
            out[name.decode("latin-1")] = value
        pos += 4 + size
    return out


def _int(fields: dict[str, bytes], name: str, fmt: str) -> int | None:
    value = fields.get(name)
    if value is None or len(value) != struct.calcsize(fmt):
        return None
    return struct.unpack(fmt, value)[0]


def _ros1_record(f: BinaryIO, path: Path, pos: int, end: int, what: str):
    """(header fields, data position, data length, next position) of the record at ``pos``,
    its lengths checked against ``end``."""
    f.seek(pos)
    raw = f.read(4)
    if len(raw) < 4 or pos + 4 > end:
        raise _bad(path, f"{what} at byte {pos} lies past the end of the file ({end} bytes)")
    (hlen,) = struct.unpack("<I", raw)
    if pos + 8 + hlen > end:
        raise _bad(path, f"{what} at byte {pos} declares a {hlen}-byte header, past byte {end}")
    header = f.read(hlen)
    (dlen,) = struct.unpack("<I", f.read(4))
    data = pos + 8 + hlen
    if data + dlen > end:
        raise _bad(path, f"{what} at byte {pos} declares {dlen} bytes of data, past byte {end}")
    return _fields(header), data, dlen, data + dlen


def check_ros1(path: Path) -> dict[int, int]:
    """Walk a ROS1 bag's header, index and chunk headers; the uncompressed size each
    chunk declares, by chunk position. InputFileError naming the bad count or length."""
    size = path.stat().st_size
    with path.open("rb") as f:
        if f.read(len(ROS1_MAGIC)) != ROS1_MAGIC:
            return {}  # rosbags names the bad magic
        fields, _, _, _ = _ros1_record(f, path, len(ROS1_MAGIC), size, "bag header record")
        if _int(fields, "op", "<B") != _OP_BAG:
            raise _bad(path, "the first record is not a bag header")
        index_pos = _int(fields, "index_pos", "<Q")
        conns = _int(fields, "conn_count", "<I")
        chunks = _int(fields, "chunk_count", "<I")
        if index_pos is None or conns is None or chunks is None:
            raise _bad(path, "bag header lacks index_pos/conn_count/chunk_count")
        if index_pos == 0 or chunks == 0:
            return {}  # rosbags tells an unindexed bag (reindex) and reads an empty one
        if index_pos > size:
            raise _bad(path, f"bag header index_pos {index_pos} lies past the end ({size} bytes)")
        room = size - index_pos
        if (conns + chunks) * 16 > room:
            raise _bad(
                path,
                f"bag header declares {conns} connections and {chunks} chunks, "
                f"the index at byte {index_pos} has {room} bytes",
            )
        pos = index_pos
        for i in range(conns):
            fields, _, _, pos = _ros1_record(f, path, pos, size, f"connection record {i}")
            if _int(fields, "op", "<B") != _OP_CONN:
                raise _bad(path, f"index record {i} at byte {index_pos} is not a connection")
        infos = []
        for i in range(chunks):
            fields, data, dlen, nxt = _ros1_record(f, path, pos, size, f"chunk info record {i}")
            chunk_pos = _int(fields, "chunk_pos", "<Q")
            count = _int(fields, "count", "<I")
            if _int(fields, "op", "<B") != _OP_CHUNK_INFO or chunk_pos is None or count is None:
                raise _bad(path, f"chunk info record {i} at byte {pos} is not one")
            if dlen < count * 8 or chunk_pos >= index_pos:
                raise _bad(
                    path,
                    f"chunk info record {i} at byte {pos}: {count} connections in {dlen} "
                    f"bytes, chunk_pos {chunk_pos} (index at {index_pos})",
                )
            f.seek(data)
            ids = {v[0] for v in struct.iter_unpack("<II", f.read(count * 8))}
            infos.append((chunk_pos, len(ids)))
            pos = nxt
        return {chunk_pos: _ros1_chunk(f, path, chunk_pos, n, index_pos) for chunk_pos, n in infos}


def _ros1_chunk(f: BinaryIO, path: Path, pos: int, indexes: int, end: int) -> int:
    fields, _, dlen, nxt = _ros1_record(f, path, pos, end, "chunk record")
    unpacked = _int(fields, "size", "<I")
    if _int(fields, "op", "<B") != _OP_CHUNK or unpacked is None:
        raise _bad(path, f"chunk info points at byte {pos}, which is not a chunk")
    compression = fields.get("compression", b"").decode("latin-1")
    if compression not in ("none", "bz2", "lz4"):
        return unpacked  # rosbags names the unsupported compression
    if compression == "none" and unpacked != dlen:
        raise _bad(
            path,
            f"uncompressed chunk at byte {pos} declares {unpacked} bytes and holds {dlen}",
        )
    if compression != "none" and unpacked > CHUNK_LIMIT:
        raise _bad(
            path,
            f"chunk at byte {pos} declares {unpacked} uncompressed bytes (limit {CHUNK_LIMIT})",
        )
    for _ in range(indexes):
        fields, _, ilen, nxt = _ros1_record(f, path, nxt, end, f"index data of chunk {pos}")
        count = _int(fields, "count", "<I")
        if _int(fields, "op", "<B") != _OP_IDX or count is None or ilen != count * 12:
            raise _bad(
                path,
                f"index data after the chunk at byte {pos} declares {count} entries "
                f"in {ilen} bytes",
            )
    return unpacked


# -- MCAP -------------------------------------------------------------------------------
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
                raise _bad(path, f"MCAP record at byte {pos} is cut")
            op, length = struct.unpack("<BQ", head)
            body = pos + 9
            if body + length > end:
                raise _bad(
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
                    raise _bad(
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
        raise _bad(path, f"MCAP chunk at byte {pos} has {length} bytes, less than its header")
    _start, _end, unpacked, _crc = struct.unpack("<QQQI", f.read(28))
    compression, used = _mcap_string(f, length - 28)
    if used < 0 or 28 + used + 8 > length:
        raise _bad(path, f"MCAP chunk at byte {pos}: compression name past the record")
    (packed,) = struct.unpack("<Q", f.read(8))
    room = length - 28 - used - 8
    if packed > room:
        raise _bad(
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
        raise _bad(path, f"MCAP statistics at byte {pos} have {length} bytes")
    (count,) = struct.unpack_from("<Q", raw)
    (map_len,) = struct.unpack_from("<I", raw, 42)
    most = room // MCAP_MESSAGE_MIN
    if count > most or 46 + map_len > length:
        raise _bad(
            path,
            f"MCAP statistics at byte {pos} declare {count} messages, the file can hold "
            f"at most {most}",
        )
    for channel, n in struct.iter_unpack("<HQ", f.read(map_len - map_len % 10)):
        if n > count:
            raise _bad(
                path,
                f"MCAP statistics at byte {pos} declare {n} messages on channel {channel}, "
                f"more than the {count} of the file",
            )


def _check_unpacked(path: Path, pos: int, compression: str, packed: int, unpacked: int) -> None:
    if compression == "" and unpacked != packed:
        raise _bad(
            path,
            f"MCAP chunk at byte {pos}: uncompressed chunk of {packed} bytes declares {unpacked}",
        )
    if unpacked > CHUNK_LIMIT:
        raise _bad(
            path,
            f"MCAP chunk at byte {pos} declares {unpacked} uncompressed bytes "
            f"(limit {CHUNK_LIMIT})",
        )


def _mcap_chunk_index(f: BinaryIO, path: Path, pos: int, length: int, end: int) -> None:
    raw = f.read(min(length, 36))
    if len(raw) < 36:
        raise _bad(path, f"MCAP chunk index at byte {pos} has {length} bytes")
    _s, _e, start, chunk_length, offsets = struct.unpack("<QQQQI", raw)
    if start + chunk_length > end or 36 + offsets + 8 > length:
        raise _bad(
            path,
            f"MCAP chunk index at byte {pos} points at {chunk_length} bytes from byte {start}, "
            f"past the data ({end} bytes)",
        )
    f.seek(pos + 9 + 36 + offsets + 8)
    compression, used = _mcap_string(f, length - 36 - offsets - 8)
    if used < 0 or 36 + offsets + 8 + used + 16 > length:
        raise _bad(path, f"MCAP chunk index at byte {pos}: fields past the record")
    packed, unpacked = struct.unpack("<QQ", f.read(16))
    if packed > chunk_length:
        raise _bad(
            path,
            f"MCAP chunk index at byte {pos} declares {packed} compressed bytes in a chunk of "
            f"{chunk_length}",
        )
    _check_unpacked(path, start, compression, packed, unpacked)


# -- SQLite -----------------------------------------------------------------------------
def check_sqlite(path: Path) -> None:
    """The SQLite header of a ``.db3``: a valid page size, and the page count it declares
    within the file."""
    size = path.stat().st_size
    with path.open("rb") as f:
        head = f.read(100)
    if len(head) < 100:
        raise _bad(path, f"SQLite file of {len(head)} bytes, the header needs 100")
    (page,) = struct.unpack_from(">H", head, 16)
    page = 65536 if page == 1 else page
    if page < 512 or page & (page - 1):
        raise _bad(path, f"SQLite page size {page} is not a power of two from 512")
    change, pages = struct.unpack_from(">II", head, 24)
    (valid_for,) = struct.unpack_from(">I", head, 92)
    if change == valid_for and pages and pages * page > size:
        raise _bad(
            path,
            f"SQLite header declares {pages} pages of {page} bytes ({pages * page} bytes), "
            f"the file has {size}",
        )


def check_bag_structure(path: Path, fmt: str) -> dict[Path, dict[int, int]]:
    """Check each file of a bag of format ``fmt``; ROS1 chunk sizes by file."""
    try:
        return _check_bag_structure(path, fmt)
    except (struct.error, OSError, UnicodeDecodeError) as err:  # a record cut mid-field
        raise _bad(path, f"unreadable record structure ({err})") from None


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
