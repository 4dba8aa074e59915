"""Decompression of bag chunks and messages, bounded by the sizes they declare.

rosbags decompresses a chunk to whatever size it expands to: a chunk of a few kB could ask
for gigabytes. A chunk may declare at most ``CHUNK_LIMIT`` uncompressed bytes (the structure
checks of ``bag_structure`` refuse more), and decompression stops at the declared size:
``bound_ros1_chunks`` gives each compressed ROS1 chunk a decompressor that stops at the size
its header declares, and ``install_bounded_decompressors`` does the same for MCAP chunks and
ROS2 per-message zstd, so a chunk that expands hugely is refused, not unpacked.
"""

from __future__ import annotations

import bz2
from collections.abc import Callable
from typing import Any

CHUNK_LIMIT = 1 << 29  # 512 MiB: the most one chunk or message may decompress to


class DecompressionLimitError(Exception):
    """Compressed data that expands past the size its header declares, or is cut."""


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
