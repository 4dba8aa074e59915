"""Read single messages of an uncompressed ROS1 bag at their index offsets.

rosbags loads each whole chunk a message is in; for a small-message topic that shares chunks
with 6 MB clouds (the IMU), reading it is a pass over the whole bag. With uncompressed chunks
(``rosbag record``'s default) the index gives each message's position, so it can be read
alone; this module does that, record by record.
"""

from __future__ import annotations

import os
import struct
from collections.abc import Iterator
from typing import Any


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
        sizes: dict[int, int] = {}
        try:
            for t_ns, pos, conn in entries:
                f = files.get(id(conn.owner))
                if f is None:
                    f = files[id(conn.owner)] = conn.owner.path.open("rb")
                f.seek(pos)
                end = sizes.setdefault(id(conn.owner), os.fstat(f.fileno()).st_size)
                while True:  # connection records may precede the message in the chunk
                    (hlen,) = struct.unpack("<I", f.read(4))
                    if f.tell() + hlen + 4 > end:  # read() would allocate hlen first
                        raise struct.error(f"record header of {hlen} bytes past the end")
                    op = _ros1_record_op(f.read(hlen))
                    (dlen,) = struct.unpack("<I", f.read(4))
                    if f.tell() + dlen > end:
                        raise struct.error(f"record of {dlen} bytes past the end")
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
