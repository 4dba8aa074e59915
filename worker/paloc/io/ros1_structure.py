"""The record structure of a ROS1 bag, walked and bounded by the file's size.

rosbags loops over the connection and chunk counts of the bag header and reads as many bytes
as a record length says; here the bag header, the index records at ``index_pos``
(connections, chunk infos) and each chunk's header and index data records are checked first,
every length against the bytes that are there (``bag_structure``).
"""

from __future__ import annotations

import struct
from pathlib import Path
from typing import BinaryIO

from paloc.io.bag_decompression import CHUNK_LIMIT
from paloc.io.bag_files import corrupt_bag

ROS1_MAGIC = b"#ROSBAG V2.0\n"
_OP_MSG, _OP_BAG, _OP_IDX, _OP_CHUNK, _OP_CHUNK_INFO, _OP_CONN = 2, 3, 4, 5, 6, 7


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
        raise corrupt_bag(path, f"{what} at byte {pos} lies past the end of the file ({end} bytes)")
    (hlen,) = struct.unpack("<I", raw)
    if pos + 8 + hlen > end:
        raise corrupt_bag(
            path, f"{what} at byte {pos} declares a {hlen}-byte header, past byte {end}"
        )
    header = f.read(hlen)
    (dlen,) = struct.unpack("<I", f.read(4))
    data = pos + 8 + hlen
    if data + dlen > end:
        raise corrupt_bag(
            path, f"{what} at byte {pos} declares {dlen} bytes of data, past byte {end}"
        )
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
            raise corrupt_bag(path, "the first record is not a bag header")
        index_pos = _int(fields, "index_pos", "<Q")
        conns = _int(fields, "conn_count", "<I")
        chunks = _int(fields, "chunk_count", "<I")
        if index_pos is None or conns is None or chunks is None:
            raise corrupt_bag(path, "bag header lacks index_pos/conn_count/chunk_count")
        if index_pos == 0 or chunks == 0:
            return {}  # rosbags tells an unindexed bag (reindex) and reads an empty one
        if index_pos > size:
            raise corrupt_bag(
                path, f"bag header index_pos {index_pos} lies past the end ({size} bytes)"
            )
        room = size - index_pos
        if (conns + chunks) * 16 > room:
            raise corrupt_bag(
                path,
                f"bag header declares {conns} connections and {chunks} chunks, "
                f"the index at byte {index_pos} has {room} bytes",
            )
        pos = index_pos
        for i in range(conns):
            fields, _, _, pos = _ros1_record(f, path, pos, size, f"connection record {i}")
            if _int(fields, "op", "<B") != _OP_CONN:
                raise corrupt_bag(path, f"index record {i} at byte {index_pos} is not a connection")
        infos = []
        for i in range(chunks):
            fields, data, dlen, nxt = _ros1_record(f, path, pos, size, f"chunk info record {i}")
            chunk_pos = _int(fields, "chunk_pos", "<Q")
            count = _int(fields, "count", "<I")
            if _int(fields, "op", "<B") != _OP_CHUNK_INFO or chunk_pos is None or count is None:
                raise corrupt_bag(path, f"chunk info record {i} at byte {pos} is not one")
            if dlen < count * 8 or chunk_pos >= index_pos:
                raise corrupt_bag(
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
        raise corrupt_bag(path, f"chunk info points at byte {pos}, which is not a chunk")
    compression = fields.get("compression", b"").decode("latin-1")
    if compression not in ("none", "bz2", "lz4"):
        return unpacked  # rosbags names the unsupported compression
    if compression == "none" and unpacked != dlen:
        raise corrupt_bag(
            path,
            f"uncompressed chunk at byte {pos} declares {unpacked} bytes and holds {dlen}",
        )
    if compression != "none" and unpacked > CHUNK_LIMIT:
        raise corrupt_bag(
            path,
            f"chunk at byte {pos} declares {unpacked} uncompressed bytes (limit {CHUNK_LIMIT})",
        )
    for _ in range(indexes):
        fields, _, ilen, nxt = _ros1_record(f, path, nxt, end, f"index data of chunk {pos}")
        count = _int(fields, "count", "<I")
        if _int(fields, "op", "<B") != _OP_IDX or count is None or ilen != count * 12:
            raise corrupt_bag(
                path,
                f"index data after the chunk at byte {pos} declares {count} entries "
                f"in {ilen} bytes",
            )
    return unpacked
