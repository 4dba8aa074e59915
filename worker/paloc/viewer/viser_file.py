"""Decode a ``.viser`` recording, to check what a file contains without a browser.

Layout (viser 1.x ``StateSerializer.serialize``): 8-byte little-endian size of the inner
payload, then one zstd stream of [8-byte LE msgpack length][msgpack header][aligned buffers].
The header is ``{durationSeconds, messages: [(t, message dict)], viserVersion,
binaryBufferLengths}``; arrays inside messages are placeholders into the buffers.
"""

from __future__ import annotations

from collections import Counter
from dataclasses import dataclass
from pathlib import Path

from paloc.errors import InputFileError


@dataclass
class ViserRecording:
    duration: float  # seconds of playback
    messages: list[tuple[float, dict]]
    version: str
    buffer_offsets: list[tuple[int, int]]  # (start, length) of each binary buffer in payload
    payload: bytes  # the decompressed inner payload

    @property
    def buffer_bytes(self) -> int:
        """Total size of the binary buffers (points, colours, meshes)."""
        return sum(length for _, length in self.buffer_offsets)

    def buffer(self, placeholder: dict) -> memoryview:
        """Raw bytes behind an array placeholder ``{"__binary_index": i, "dtype": ...}``."""
        start, length = self.buffer_offsets[placeholder["__binary_index"]]
        return memoryview(self.payload)[start : start + length]

    def types(self) -> Counter:
        """Message type -> count, e.g. ``PointCloudMessage``."""
        return Counter(m["type"] for _, m in self.messages)

    def nodes(self, message_type: str) -> list[str]:
        """Scene node names created by messages of ``message_type``."""
        return [m["name"] for _, m in self.messages if m["type"] == message_type]

    def after(self, t: float) -> list[tuple[float, dict]]:
        """Messages played after time ``t`` (the animation, past the initial snapshot)."""
        return [(ts, m) for ts, m in self.messages if ts > t]


def read_viser(path: str | Path) -> ViserRecording:
    import msgspec
    import zstandard

    path = Path(path)
    data = path.read_bytes()
    if len(data) < 16:
        raise InputFileError(path, f"{len(data)} bytes: too short for a .viser recording")
    inner_size = int.from_bytes(data[:8], "little")
    try:
        inner = zstandard.ZstdDecompressor().decompress(data[8:], max_output_size=inner_size)
    except zstandard.ZstdError as error:
        raise InputFileError(path, f"not a zstd-compressed .viser recording ({error})") from error
    if len(inner) != inner_size:
        raise InputFileError(path, f"payload is {len(inner)} bytes, header says {inner_size}")
    header_len = int.from_bytes(inner[:8], "little")
    try:
        header = msgspec.msgpack.decode(inner[8 : 8 + header_len])
    except msgspec.DecodeError as error:
        raise InputFileError(path, f"bad msgpack header ({error})") from error
    offsets, pos = [], 8 + header_len
    for length in header["binaryBufferLengths"]:
        pos += (8 - pos % 8) % 8  # buffers are 8-byte aligned
        offsets.append((pos, int(length)))
        pos += int(length)
    if pos > len(inner):
        raise InputFileError(path, f"buffers end at byte {pos}, payload has {len(inner)}")
    return ViserRecording(
        duration=float(header["durationSeconds"]),
        messages=[(float(t), m) for t, m in header["messages"]],
        version=str(header["viserVersion"]),
        buffer_offsets=offsets,
        payload=inner,
    )
