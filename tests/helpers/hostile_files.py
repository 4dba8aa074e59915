"""A corpus of lying, truncated and hostile input files, generated into a directory.

Every reader of ``paloc.io`` must refuse each of these with one ``InputFileError`` line
naming the file, quickly and without allocating for what the header claims. The files are
made from small valid ones (written here or by the project's writers) by patching a count,
length or offset in place, by cutting them, by replacing a chunk with one that expands
hugely, or by pairing a valid magic with garbage. ``hostile_files(root)`` writes them and
returns one ``Hostile`` per file; ``valid_files(root)`` the files they were made from, which
must still read. ``refuse(case)`` runs the library entry point of the case's format.
"""

from __future__ import annotations

import bz2
import functools
import json
import struct
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

MAP_FORMATS = ("pcd", "ply", "las", "laz", "e57")
BAG_FORMATS = ("ros1", "mcap", "db3")
DIR_FORMATS = ("ros2dir",)  # a ROS2 bag directory: metadata.yaml and its storage files
TRAJECTORY_FORMATS = ("tum", "kitti", "csv")
SUFFIX = {"ros1": ".bag", "mcap": ".mcap", "db3": ".db3", "pcap": ".pcap", "csv": ".csv"}
HUGE32, HUGE64 = 0xFFFF_FFF0, 4_000_000_000_000


@dataclass(frozen=True)
class Hostile:
    path: Path
    format: str  # pcd ply las laz e57 / ros1 mcap db3 ros2dir / pcap / tum kitti csv
    kind: str  # what is wrong, e.g. "las-vlr-count", "cut-50%", "bz2-bomb"

    @property
    def id(self) -> str:
        return self.path.name


# -- small helpers ------------------------------------------------------------------------
def _pack_into(data: bytes, offset: int, fmt: str, value: int) -> bytes:
    out = bytearray(data)
    struct.pack_into(fmt, out, offset, value)
    return bytes(out)


def _cuts(data: bytes, fractions=(0.02, 0.1, 0.3, 0.5, 0.7, 0.9, 0.99)) -> list[bytes]:
    return [data[: max(1, int(len(data) * f))] for f in fractions]


@functools.lru_cache
def _bomb(kind: str) -> bytes:
    """Concatenated frames of zeros that expand to 0.5-2 GiB from 12 kB (bz2), 64 kB
    (zstd) or 2 MB (lz4)."""
    if kind == "bz2":
        return bz2.compress(bytes(8 << 20)) * 256
    if kind == "lz4":
        import lz4.frame

        return lz4.frame.compress(bytes(64 << 20)) * 8
    from backports import zstd

    return zstd.compress(bytes(256 << 20)) * 8


# -- point clouds -------------------------------------------------------------------------
def _pcd(kind: str, points: int, body: bytes, fields="x y z", sizes="4 4 4", counts=None):
    n = len(fields.split())
    counts = counts or " ".join(["1"] * n)
    header = (
        f"# .PCD v0.7\nVERSION 0.7\nFIELDS {fields}\nSIZE {sizes}\nTYPE {' '.join('F' * n)}\n"
        f"COUNT {counts}\nWIDTH {points}\nHEIGHT 1\nVIEWPOINT 0 0 0 1 0 0 0\n"
        f"POINTS {points}\nDATA {kind}\n"
    )
    return header.encode() + body


def _lzf_literal(data: bytes) -> bytes:
    """LZF stream of literal runs only (a valid LZF stream, 32 bytes a run)."""
    out = bytearray()
    for i in range(0, len(data), 32):
        run = data[i : i + 32]
        out += bytes([len(run) - 1]) + run
    return bytes(out)


def _lzf_bomb(size: int) -> bytes:
    """LZF that expands to ``size`` zeros: one literal, then back-references of 264 bytes."""
    out = bytearray(b"\x00\x00")
    for _ in range(max(0, size - 1) // 264):
        out += b"\xe0\xff\x00"  # length 7 + 255 + 2 = 264, offset 1
    return bytes(out)


def _pcd_cases() -> list[tuple[str, bytes]]:
    xyz = np.random.default_rng(1).uniform(-5, 5, (100, 3)).astype("<f4")
    binary = _pcd("binary", 100, xyz.tobytes())
    ascii_ = _pcd("ascii", 100, "".join(f"{a} {b} {c}\n" for a, b, c in xyz).encode())
    soa = xyz.T.copy().tobytes()
    packed = _lzf_literal(soa)
    compressed = _pcd("binary_compressed", 100, struct.pack("<II", len(packed), len(soa)) + packed)
    cases = [
        ("binary-points-4e9", _pcd("binary", 4_000_000_000, xyz.tobytes())),
        ("binary-points-1e7", _pcd("binary", 10_000_000, xyz.tobytes())),
        ("binary-no-size", binary.replace(b"SIZE 4 4 4\n", b"")),
        ("binary-sizes-short", binary.replace(b"SIZE 4 4 4\n", b"SIZE 4 4\n")),
        ("binary-size-zero", binary.replace(b"SIZE 4 4 4\n", b"SIZE 0 0 0\n")),
        ("binary-count-huge", binary.replace(b"COUNT 1 1 1\n", b"COUNT 1 1 100000000\n")),
        ("binary-negative", binary.replace(b"POINTS 100\n", b"POINTS -5\n")),
        ("binary-width-4e9", binary.replace(b"WIDTH 100\n", b"WIDTH 4000000000\n")),
        ("binary-height-4e9", binary.replace(b"HEIGHT 1\n", b"HEIGHT 4000000000\n")),
        ("ascii-points-4e9", _pcd("ascii", 4_000_000_000, b"1 2 3\n" * 10)),
        ("ascii-points-1e8", _pcd("ascii", 100_000_000, b"1 2 3\n" * 10)),
        ("compressed-points-1e8", compressed.replace(b"POINTS 100\n", b"POINTS 100000000\n")),
        (
            "compressed-size-past-eof",
            _pcd("binary_compressed", 100, struct.pack("<II", 1 << 31, len(soa)) + packed),
        ),
        (
            "compressed-unpacked-lies",
            _pcd("binary_compressed", 100, struct.pack("<II", len(packed), 1 << 31) + packed),
        ),
        ("compressed-no-sizes", _pcd("binary_compressed", 100, b"\x01\x02")),
        (
            "compressed-lzf-bomb",
            _pcd(
                "binary_compressed",
                40_000_000,
                struct.pack("<II", len(b := _lzf_bomb(1 << 20)), 480_000_000) + b,
            ),
        ),
        ("no-data-line", binary.replace(b"DATA binary\n", b"")),
        ("data-kind", binary.replace(b"DATA binary\n", b"DATA lzma\n")),
        ("garbage-header", b"# .PCD v0.7\n" + np.random.default_rng(2).bytes(4000)),
    ]
    cases += [(f"cut-binary-{i}", c) for i, c in enumerate(_cuts(binary)[2:])]
    cases += [(f"cut-ascii-{i}", c) for i, c in enumerate(_cuts(ascii_)[3:])]
    cases += [(f"cut-compressed-{i}", c) for i, c in enumerate(_cuts(compressed)[3:])]
    return cases


def _ply(fmt: str, elements: list[tuple[str, int, list[str]]], body: bytes) -> bytes:
    lines = ["ply", f"format {fmt} 1.0"]
    for name, count, props in elements:
        lines.append(f"element {name} {count}")
        lines += [f"property {p}" for p in props]
    return ("\n".join([*lines, "end_header"]) + "\n").encode() + body


def _ply_cases() -> list[tuple[str, bytes]]:
    xyz = np.random.default_rng(3).uniform(-5, 5, (100, 3)).astype("<f4")
    vertex = ("vertex", 100, ["float x", "float y", "float z"])
    binary = _ply("binary_little_endian", [vertex], xyz.tobytes())
    ascii_ = _ply("ascii", [vertex], "".join(f"{a} {b} {c}\n" for a, b, c in xyz).encode())
    face = ("face", 4_000_000_000, ["list uchar int vertex_indices"])
    cases = [
        ("vertex-4e9", binary.replace(b"vertex 100", b"vertex 4000000000")),
        ("vertex-1e7", binary.replace(b"vertex 100", b"vertex 10000000")),
        ("ascii-vertex-4e9", ascii_.replace(b"vertex 100", b"vertex 4000000000")),
        ("faces-4e9", _ply("binary_little_endian", [vertex, face], xyz.tobytes())),
        ("ascii-faces-4e9", _ply("ascii", [vertex, face], b"1 2 3\n" * 100)),
        (
            "list-vertex-1e9",
            _ply(
                "binary_little_endian",
                [("vertex", 10**9, ["float x", "float y", "float z", "list uchar float n"])],
                xyz.tobytes(),
            ),
        ),
        ("element-count-word", binary.replace(b"vertex 100", b"vertex many")),
        (
            "element-count-missing",
            _ply("ascii", [vertex, ("face", 0, [])], b"").replace(
                b"element face 0", b"element face"
            ),
        ),
        ("garbage-body", b"ply\n" + np.random.default_rng(4).bytes(4000)),
    ]
    cases += [(f"cut-binary-{i}", c) for i, c in enumerate(_cuts(binary)[2:])]
    cases += [(f"cut-ascii-{i}", c) for i, c in enumerate(_cuts(ascii_)[3:])]
    return cases


def _las_base(compress: bool, version: str = "1.2", fmt: int = 3) -> bytes:
    import io

    import laspy

    las = laspy.LasData(laspy.LasHeader(point_format=fmt, version=version))
    rng = np.random.default_rng(5)
    las.x, las.y, las.z = rng.uniform(0, 50, (3, 200))
    buf = io.BytesIO()
    las.write(buf, do_compress=compress)
    return buf.getvalue()


def _las_cases(compress: bool) -> list[tuple[str, bytes]]:
    base = _las_base(compress)
    base14 = _las_base(compress, "1.4", 6)
    (offset,) = struct.unpack_from("<I", base, 96)
    cases = [
        ("vlrs-4e9", _pack_into(base, 100, "<I", 4_000_000_000)),
        ("vlrs-1000", _pack_into(base, 100, "<I", 1000)),
        ("points-4e9", _pack_into(base, 107, "<I", 4_000_000_000)),
        ("points-1e7", _pack_into(base, 107, "<I", 10_000_000)),
        ("points-1e8", _pack_into(base, 107, "<I", 100_000_000)),
        ("points64-4e12", _pack_into(base14, 247, "<Q", HUGE64)),
        ("points64-1e8", _pack_into(base14, 247, "<Q", 100_000_000)),
        ("evlrs-4e9", _pack_into(_pack_into(base14, 243, "<I", 4_000_000_000), 235, "<Q", 400)),
        ("evlr-start-past-eof", _pack_into(_pack_into(base14, 243, "<I", 1), 235, "<Q", HUGE64)),
        ("offset-past-eof", _pack_into(base, 96, "<I", HUGE32)),
        ("offset-inside-header", _pack_into(base, 96, "<I", 100)),
        ("header-size-huge", _pack_into(base, 94, "<H", 65000)),
        ("header-size-small", _pack_into(base, 94, "<H", 10)),
        ("record-length-huge", _pack_into(base, 105, "<H", 65535)),
        ("record-length-short", _pack_into(base, 105, "<H", 3)),
        ("point-format-63", _pack_into(base, 104, "<B", 63 | (0x80 if compress else 0))),
        ("version-9", _pack_into(base, 24, "<B", 9)),
        ("header-only-227", base[:227]),
        ("header-only-vlrs", _pack_into(base[:227], 100, "<I", 4_000_000_000)),
        ("signature-only", b"LASF" + bytes(20)),
        ("garbage", b"LASF" + np.random.default_rng(6).bytes(3000)),
    ]
    if offset > 227 + 54:  # a VLR to lie about (LAZ: the laszip VLR)
        cases.append(("vlr-length-huge", _pack_into(base, 227 + 20, "<H", 65535)))
    if compress:
        (table,) = struct.unpack_from("<q", base, offset)
        cases += [
            ("chunk-table-past-eof", _pack_into(base, offset, "<q", HUGE64)),
            ("chunk-table-before-data", _pack_into(base, offset, "<q", 10)),
            ("chunks-4e9", _pack_into(base, table + 4, "<I", 4_000_000_000)),
            ("points-past-chunks", _pack_into(base, 107, "<I", 60_000)),
        ]
    cases += [(f"cut-{i}", c) for i, c in enumerate(_cuts(base)[1:])]
    return cases


def _e57_base(root: Path) -> bytes:
    import pye57

    path = root / "_base.e57"
    rng = np.random.default_rng(7)
    data = {k: rng.uniform(0, 10, 300) for k in ("cartesianX", "cartesianY", "cartesianZ")}
    e57 = pye57.E57(str(path), mode="w")
    e57.write_scan_raw(data)
    e57.close()
    raw = path.read_bytes()
    path.unlink()
    return raw


def _e57_cases(root: Path) -> list[tuple[str, bytes]]:
    base = _e57_base(root)
    cases = [
        ("length-huge", _pack_into(base, 16, "<Q", HUGE64)),
        ("length-short", _pack_into(base, 16, "<Q", 1024)),
        ("xml-offset-past-eof", _pack_into(base, 24, "<Q", HUGE64)),
        ("xml-length-huge", _pack_into(base, 32, "<Q", HUGE64)),
        ("page-size", _pack_into(base, 40, "<Q", 7)),
        ("version-9", _pack_into(base, 8, "<I", 9)),
        ("header-only", base[:48]),
        ("signature-only", b"ASTM-E57"),
        ("garbage", b"ASTM-E57" + np.random.default_rng(8).bytes(4096)),
    ]
    counted = _e57_record_count(base, 300, 10**11)
    if counted is not None:
        cases.append(("record-count-1e11", counted))
    counted = _e57_record_count(base, 300, 9000)  # within the bound: the data runs out
    if counted is not None:
        cases.append(("record-count-9000", counted))
    cases += [(f"cut-{i}", c) for i, c in enumerate(_cuts(base)[1:])]
    return cases


@functools.lru_cache
def _crc32c_table() -> tuple[int, ...]:
    table = []
    for i in range(256):
        c = i
        for _ in range(8):
            c = (c >> 1) ^ 0x82F63B78 if c & 1 else c >> 1
        table.append(c)
    return tuple(table)


def _crc32c(data: bytes) -> int:
    table, c = _crc32c_table(), 0xFFFFFFFF
    for b in data:
        c = table[(c ^ b) & 0xFF] ^ (c >> 8)
    return c ^ 0xFFFFFFFF


def _e57_record_count(base: bytes, count: int, lie: int) -> bytes | None:
    """The E57 with its scan's recordCount replaced by ``lie`` (same XML length: spaces of
    indentation dropped), page CRCs recomputed; None if the layout is not as expected."""
    pages = [bytearray(base[i : i + 1024]) for i in range(0, len(base), 1024)]
    if any(len(p) != 1024 for p in pages):
        return None
    order = ">" if struct.unpack(">I", pages[0][1020:])[0] == _crc32c(pages[0][:1020]) else "<"
    if struct.unpack(order + "I", pages[0][1020:])[0] != _crc32c(pages[0][:1020]):
        return None
    logical = bytearray(b"".join(bytes(p[:1020]) for p in pages))
    old = f'recordCount="{count}"'.encode()
    at = logical.find(old)
    grow = len(str(lie)) - len(str(count))
    indent = logical.rfind(b"\n" + b" " * (grow + 1), 0, max(at, 0))
    if at < 0 or indent < 0 or indent > at:
        return None
    logical[at : at + len(old)] = f'recordCount="{lie}"'.encode()
    del logical[indent + 1 : indent + 1 + grow]
    out = bytearray()
    for i in range(len(pages)):
        page = bytes(logical[i * 1020 : (i + 1) * 1020])
        out += page + struct.pack(order + "I", _crc32c(page))
    return bytes(out)


# -- bags ---------------------------------------------------------------------------------
def _ros1_records(data: bytes, start: int = 13):
    """(position, op, {field: (value offset, value length)}, data position, data length)."""
    out, pos = [], start
    while pos + 8 <= len(data):
        (hlen,) = struct.unpack_from("<I", data, pos)
        fields, at = {}, pos + 4
        while at < pos + 4 + hlen:
            (flen,) = struct.unpack_from("<I", data, at)
            name, _, _ = data[at + 4 : at + 4 + flen].partition(b"=")
            fields[name.decode()] = (at + 4 + len(name) + 1, flen - len(name) - 1)
            at += 4 + flen
        (dlen,) = struct.unpack_from("<I", data, pos + 4 + hlen)
        dpos = pos + 8 + hlen
        op = data[fields["op"][0]] if "op" in fields else -1
        out.append((pos, op, fields, dpos, dlen))
        pos = dpos + dlen
    return out


def _ros1_field(data: bytes, record, name: str, value: int) -> bytes:
    offset, size = record[2][name]
    return _pack_into(data, offset, {1: "<B", 4: "<I", 8: "<Q"}[size], value)


def _ros1_rec(fields: dict[str, bytes], body: bytes) -> bytes:
    head = b"".join(
        struct.pack("<I", len(k) + 1 + len(v)) + k.encode() + b"=" + v for k, v in fields.items()
    )
    return struct.pack("<I", len(head)) + head + struct.pack("<I", len(body)) + body


def _ros1_rechunk(data: bytes, compression: str, payload: bytes | None = None) -> bytes:
    """The bag with its first chunk's data replaced by ``payload`` (default: the chunk
    compressed), the chunk header, index_pos and later chunk positions moved to match."""
    records = _ros1_records(data)
    chunk = next(r for r in records if r[1] == 5)
    raw = data[chunk[3] : chunk[3] + chunk[4]]
    if payload is None:
        if compression == "bz2":
            payload = bz2.compress(raw)
        else:
            import lz4.frame

            payload = lz4.frame.compress(raw)
    new = _ros1_rec(
        {"op": b"\x05", "compression": compression.encode(), "size": struct.pack("<I", len(raw))},
        payload,
    )
    old_end = chunk[3] + chunk[4]
    delta = len(new) - (old_end - chunk[0])
    out = data[: chunk[0]] + new + data[old_end:]
    for rec in _ros1_records(out):
        if rec[1] == 3:
            (index_pos,) = struct.unpack_from("<Q", out, rec[2]["index_pos"][0])
            out = _ros1_field(out, rec, "index_pos", index_pos + delta)
        elif rec[1] == 6:
            (pos,) = struct.unpack_from("<Q", out, rec[2]["chunk_pos"][0])
            if pos > chunk[0]:
                out = _ros1_field(out, rec, "chunk_pos", pos + delta)
    return out


def _ros1_cases(base: bytes, bad_cloud: dict[str, bytes]) -> list[tuple[str, bytes]]:
    recs = _ros1_records(base)
    bag = next(r for r in recs if r[1] == 3)
    chunk = next(r for r in recs if r[1] == 5)
    info = next(r for r in recs if r[1] == 6)
    conn = next(r for r in recs if r[1] == 7 and r[0] > bag[3] + bag[4] + 8 and r[0] > chunk[0])
    index = next(r for r in recs if r[1] == 4)
    cases = [
        ("conn-count-4e9", _ros1_field(base, bag, "conn_count", HUGE32)),
        ("chunk-count-4e9", _ros1_field(base, bag, "chunk_count", HUGE32)),
        ("chunk-count-1000", _ros1_field(base, bag, "chunk_count", 1000)),
        ("index-pos-past-eof", _ros1_field(base, bag, "index_pos", HUGE64)),
        ("index-pos-1", _ros1_field(base, bag, "index_pos", 1)),
        ("chunk-pos-past-eof", _ros1_field(base, info, "chunk_pos", HUGE64)),
        ("chunk-info-count-4e9", _ros1_field(base, info, "count", HUGE32)),
        ("chunk-size-4e9", _ros1_field(base, chunk, "size", HUGE32)),
        ("index-count-4e9", _ros1_field(base, index, "count", HUGE32)),
        ("bag-header-length", _pack_into(base, bag[0], "<I", HUGE32)),
        ("conn-header-length", _pack_into(base, conn[0], "<I", HUGE32)),
        ("chunk-data-length", _pack_into(base, chunk[3] - 4, "<I", HUGE32)),
        ("info-data-length", _pack_into(base, info[3] - 4, "<I", HUGE32)),
        ("index-data-length", _pack_into(base, index[3] - 4, "<I", HUGE32)),
        ("magic-only", base[:13]),
        ("header-only", base[: bag[3] + bag[4]]),
        ("garbage", base[:13] + np.random.default_rng(9).bytes(5000)),
        ("garbage-after-header", base[: bag[3] + bag[4]] + np.random.default_rng(10).bytes(5000)),
        ("bz2-bomb", _ros1_rechunk(base, "bz2", _bomb("bz2"))),
        ("lz4-bomb", _ros1_rechunk(base, "lz4", _bomb("lz4"))),
        (
            "bz2-size-4e9",
            _ros1_field(b := _ros1_rechunk(base, "bz2"), _chunk_of(b), "size", HUGE32),
        ),
        ("bz2-garbage", _ros1_rechunk(base, "bz2", b"BZh9" + np.random.default_rng(11).bytes(900))),
        ("lz4-cut", _ros1_rechunk(base, "lz4", _ros1_lz4(base)[:-40])),
    ]
    # a message record inside the chunk whose lengths lie (read at its index offset)
    inner = _ros1_records(base[chunk[3] : chunk[3] + chunk[4]], 0)
    msg = next(r for r in inner if r[1] == 2)
    cases.append(("message-length", _pack_into(base, chunk[3] + msg[3] - 4, "<I", HUGE32)))
    cases.append(("message-header-length", _pack_into(base, chunk[3] + msg[0], "<I", HUGE32)))
    cases += [(f"cloud-{k}", v) for k, v in bad_cloud.items()]
    cases += [(f"cut-{i}", c) for i, c in enumerate(_cuts(base))]
    return cases


def _chunk_of(data: bytes):
    return next(r for r in _ros1_records(data) if r[1] == 5)


def _ros1_lz4(base: bytes) -> bytes:
    import lz4.frame

    chunk = _chunk_of(base)
    return lz4.frame.compress(base[chunk[3] : chunk[3] + chunk[4]])


def _mcap_records(data: bytes):
    """(position, op, length) of the top-level records between the magics."""
    out, pos = [], 8
    while pos + 9 <= len(data) - 8:
        op, length = struct.unpack_from("<BQ", data, pos)
        out.append((pos, op, length))
        pos += 9 + length
    return out


def _mcap_str(s: str) -> bytes:
    return struct.pack("<I", len(s)) + s.encode()


def _mcap_unsummarised(data: bytes, compression: str, payload: bytes | None = None) -> bytes:
    """The MCAP's data section with every chunk recompressed (or its data replaced by
    ``payload``), message indexes and summary dropped: a file rosbags reads by scanning."""
    from backports import zstd

    out = bytearray(data[:8])
    for pos, op, length in _mcap_records(data):
        body = data[pos + 9 : pos + 9 + length]
        if op == 0x0F:  # data end: the summary that follows is dropped
            break
        if op == 0x07:
            continue
        if op == 0x06:
            start, end, unpacked, _crc = struct.unpack_from("<QQQI", body)
            (n,) = struct.unpack_from("<I", body, 28)
            (packed,) = struct.unpack_from("<Q", body, 32 + n)
            raw = body[40 + n : 40 + n + packed]  # the writers' chunks here are plain
            if payload is not None:
                blob = payload
            elif compression == "zstd":
                blob = zstd.compress(raw)
            else:
                import lz4.frame

                blob = lz4.frame.compress(raw)
            body = (
                struct.pack("<QQQI", start, end, unpacked, 0)
                + _mcap_str(compression)
                + struct.pack("<Q", len(blob))
                + blob
            )
        out += struct.pack("<BQ", op, len(body)) + body
        if op == 0x06 and payload is not None:
            payload = b""  # one bomb is enough; later chunks keep no data
    out += struct.pack("<BQI", 0x0F, 4, 0)
    out += struct.pack("<BQQQI", 0x02, 20, 0, 0, 0) + data[:8]
    return bytes(out)


def _mcap_cases(base: bytes, bad_cloud: dict[str, bytes]) -> list[tuple[str, bytes]]:
    recs = _mcap_records(base)
    chunk = next(r for r in recs if r[1] == 0x06)
    index = next((r for r in recs if r[1] == 0x08), None)
    footer = next(r for r in recs if r[1] == 0x02)
    (n,) = struct.unpack_from("<I", base, chunk[0] + 9 + 28)
    cases = [
        ("chunk-length-huge", _pack_into(base, chunk[0] + 1, "<Q", HUGE64)),
        ("chunk-unpacked-huge", _pack_into(base, chunk[0] + 9 + 16, "<Q", HUGE64)),
        ("chunk-unpacked-lies", _pack_into(base, chunk[0] + 9 + 16, "<Q", 7)),
        ("chunk-packed-huge", _pack_into(base, chunk[0] + 9 + 32 + n, "<Q", HUGE64)),
        ("chunk-compression-len", _pack_into(base, chunk[0] + 9 + 28, "<I", HUGE32)),
        ("footer-summary-past", _pack_into(base, footer[0] + 9, "<Q", HUGE64)),
        ("first-record-length", _pack_into(base, 9, "<Q", HUGE64)),
        ("magic-only", base[:8]),
        ("magic-both", base[:8] + base[-8:]),
        ("garbage", base[:8] + np.random.default_rng(12).bytes(5000) + base[-8:]),
        ("garbage-no-end", base[:8] + np.random.default_rng(13).bytes(5000)),
        ("zstd-bomb", _mcap_unsummarised(base, "zstd", _bomb("zstd"))),
        ("lz4-bomb", _mcap_unsummarised(base, "lz4", _bomb("lz4"))),
        ("zstd-garbage", _mcap_unsummarised(base, "zstd", np.random.default_rng(14).bytes(900))),
    ]
    stats = next((r for r in recs if r[1] == 0x0B), None)
    if stats is not None:
        cases += [
            ("statistics-count-4e12", _pack_into(base, stats[0] + 9, "<Q", HUGE64)),
            ("statistics-channel-4e12", _pack_into(base, stats[0] + 9 + 46 + 2, "<Q", HUGE64)),
        ]
    if index is not None:
        at = index[0] + 9
        (offsets,) = struct.unpack_from("<I", base, at + 32)
        cases += [
            ("index-chunk-start", _pack_into(base, at + 16, "<Q", HUGE64)),
            ("index-chunk-length", _pack_into(base, at + 24, "<Q", HUGE64)),
            ("index-offsets-len", _pack_into(base, at + 32, "<I", HUGE32)),
        ]
        (cn,) = struct.unpack_from("<I", base, at + 36 + offsets + 8)
        sizes = at + 36 + offsets + 8 + 4 + cn
        cases += [
            ("index-packed-huge", _pack_into(base, sizes, "<Q", HUGE64)),
            ("index-unpacked-huge", _pack_into(base, sizes + 8, "<Q", HUGE64)),
        ]
    cases += [(f"cloud-{k}", v) for k, v in bad_cloud.items()]
    cases += [(f"cut-{i}", c) for i, c in enumerate(_cuts(base))]
    return cases


def _db3_cases(base: bytes) -> list[tuple[str, bytes]]:
    return [
        ("pages-4e9", _pack_into(base, 28, ">I", HUGE32)),
        ("page-size-3", _pack_into(base, 16, ">H", 3)),
        ("header-only", base[:100]),
        ("magic-only", base[:16]),
        ("garbage", base[:16] + np.random.default_rng(15).bytes(8192)),
        ("garbage-after-header", base[:100] + np.random.default_rng(16).bytes(8192)),
        *[(f"cut-{i}", c) for i, c in enumerate(_cuts(base, (0.3, 0.5, 0.7, 0.9)))],
    ]


def _lying_clouds(fmt: str, root: Path) -> dict[str, Path]:
    """Bags with one PointCloud2 whose header lies about its data."""
    from paloc.io.bag_writer import BagWriter

    lies = {
        "width-1e9": {"width": 10**9},
        "height-1e9": {"height": 10**9},
        "step-huge": {"point_step": HUGE32, "row_step": HUGE32},
        "row-step-huge": {"row_step": HUGE32, "height": 2},
        "field-outside": {"fields_offset": 10**6},
        "field-datatype": {"fields_datatype": 99},
    }
    out = {}
    for name, lie in lies.items():
        path = root / f"_cloud_{fmt}_{name}{SUFFIX[fmt]}"
        width = lie.get("width", 10)
        offset = lie.get("fields_offset", 0)
        datatype = lie.get("fields_datatype", 7)
        fields = [
            {"name": n, "offset": offset + 4 * i, "datatype": datatype, "count": 1}
            for i, n in enumerate("xyz")
        ]
        msg = {
            "height": lie.get("height", 1),
            "width": width,
            "fields": fields,
            "is_bigendian": False,
            "point_step": lie.get("point_step", 12),
            "row_step": lie.get("row_step", 120),
            "data": np.zeros(120, np.uint8),
            "is_dense": True,
        }
        with BagWriter(path, "sqlite" if fmt == "db3" else fmt) as writer:
            writer.write("/points", "sensor_msgs/msg/PointCloud2", 10**18, msg, frame_id="lidar")
        out[name] = _single_file(path)
    return out


def _lying_livox(fmt: str, root: Path) -> dict[str, bytes]:
    """A bag of one Livox CustomMsg whose points array declares 4e9 points (and one whose
    ``point_num`` does), patched in the file's plain chunk."""
    from paloc.io.bag_writer import BagWriter

    path = root / f"_livox_{fmt}{SUFFIX[fmt]}"
    package = "livox_ros_driver"
    with BagWriter(path, fmt) as writer:
        types = writer.typestore.types
        point = types[f"{package}/msg/CustomPoint"]
        points = [
            point(offset_time=i, x=1.0 + i, y=2.0, z=3.0, reflectivity=1, tag=16, line=0)
            for i in range(10)
        ]
        msg = types[f"{package}/msg/CustomMsg"](
            header=writer.header(10**18, "livox"),
            timebase=10**18,
            point_num=10,
            lidar_id=0,
            rsvd=np.zeros(3, np.uint8),
            points=points,
        )
        writer.write("/livox/lidar", f"{package}/msg/CustomMsg", 10**18, msg)
    data = _single_file(path).read_bytes()
    path.unlink()
    first = struct.pack("<I", 0) + struct.pack("<f", 1.0)  # offset_time 0, x 1.0
    at = data.find(first)
    if at < 0:
        return {}
    count = at - 4  # the points array's length, just before the first point
    num = data.rfind(struct.pack("<I", 10), 0, count)  # point_num, before lidar_id/rsvd
    return {
        "livox-points-4e9": _pack_into(data, count, "<I", HUGE32),
        "livox-point-num-4e9": _pack_into(_pack_into(data, count, "<I", HUGE32), num, "<I", HUGE32),
    }


def _ros2_dirs(root: Path, mcaps: dict[str, bytes]) -> list[Hostile]:
    """ROS2 bag directories (metadata.yaml + one .mcap) whose storage file lies, or whose
    metadata is garbage."""
    import shutil

    from helpers.bags import write_sequence

    template = root / "_ros2"
    write_sequence(template, "mcap", scans=2, imu_rate=100)
    inner = next(template.glob("*.mcap")).name
    out = []
    for kind in ("chunk-unpacked-huge", "chunk-packed-huge", "zstd-bomb", "cut-3", "garbage"):
        path = root / f"ros2dir-{kind}"
        shutil.copytree(template, path)
        (path / inner).write_bytes(mcaps[kind])
        out.append(Hostile(path, "ros2dir", kind))
    for kind, text in (("metadata-garbage", ":\n\t- ]["), ("metadata-empty", "")):
        path = root / f"ros2dir-{kind}"
        shutil.copytree(template, path)
        (path / "metadata.yaml").write_text(text)
        out.append(Hostile(path, "ros2dir", kind))
    shutil.rmtree(template)
    return out


def _zstd_declaring(size: int) -> bytes:
    """One zstd frame of 256 MiB of zeros whose header declares ``size`` bytes instead."""
    frame = bytearray(_bomb("zstd")[: len(_bomb("zstd")) // 8])
    descriptor = frame[4]
    assert descriptor >> 6 == 2 and not descriptor & 3, "a 4-byte content size, no dictionary"
    at = 5 + (0 if (descriptor >> 5) & 1 else 1)
    struct.pack_into("<I", frame, at, size)
    return bytes(frame)


def _ros2_message_bombs(root: Path) -> list[Hostile]:
    """ROS2 SQLite bag directories compressed per message (zstd), whose first PointCloud2
    is replaced by a frame declaring 4e9 bytes, or declaring 1000 and expanding to 256 MiB."""
    import shutil
    import sqlite3

    from helpers.bags import write_sequence

    template = root / "_ros2_zstd"
    write_sequence(template, "sqlite", scans=2, imu_rate=100, compression="zstd")
    out = []
    for kind, size in (("message-declares-4e9", 4_000_000_000), ("message-lies-1000", 1000)):
        path = root / f"ros2dir-{kind}"
        shutil.copytree(template, path)
        db = sqlite3.connect(next(path.glob("*.db3")))
        with db:
            (topic,) = db.execute("SELECT id FROM topics WHERE name = '/points'").fetchone()
            (first,) = db.execute(
                "SELECT min(id) FROM messages WHERE topic_id = ?", (topic,)
            ).fetchone()
            db.execute("UPDATE messages SET data = ? WHERE id = ?", (_zstd_declaring(size), first))
        db.close()
        out.append(Hostile(path, "ros2dir", kind))
    shutil.rmtree(template)
    return out


def _bag_bases(root: Path) -> dict[str, Path]:
    from helpers.bags import write_sequence

    out = {}
    for fmt in BAG_FORMATS:
        path = root / f"_valid{SUFFIX[fmt]}"
        write_sequence(path, "sqlite" if fmt == "db3" else fmt, scans=2, imu_rate=100)
        out[fmt] = _single_file(path)
    return out


def _single_file(path: Path) -> Path:
    """The storage file of a ROS2 bag directory, moved to ``path`` itself (a ROS1 bag is one)."""
    if path.is_file():
        return path
    inner = next(p for p in path.iterdir() if p.suffix in (".mcap", ".db3"))
    moved = path.with_name(path.name + ".tmp")
    inner.rename(moved)
    for p in path.iterdir():
        p.unlink()
    path.rmdir()
    moved.rename(path)
    return path


# -- pcap and trajectories ----------------------------------------------------------------
def _pcap_base(root: Path) -> tuple[bytes, dict]:
    from helpers.ouster_pcap import LIDAR_PORT, Datagram, lidar_packets, metadata, write_pcap

    meta = metadata()
    rng = np.random.default_rng(17)
    datagrams = []
    for frame in range(3):
        range_mm = rng.integers(1000, 20000, (16, 64)) // 8 * 8
        stamps = 10**18 + frame * 100_000_000 + np.arange(64) * 1_562_500
        packets = lidar_packets(meta, range_mm, rng.integers(0, 256, (16, 64)), stamps, frame)
        datagrams += [Datagram(LIDAR_PORT, p) for p in packets]
    path = write_pcap(root / "_base.pcap", datagrams)
    raw = path.read_bytes()
    path.unlink()
    return raw, meta


def _pcap_cases(base: bytes) -> list[tuple[str, bytes]]:
    first = 24
    (incl,) = struct.unpack_from("<I", base, first + 8)
    second = first + 16 + incl
    cases = [
        ("record-incl-huge", _pack_into(base, first + 8, "<I", HUGE32)),
        ("record-incl-past-orig", _pack_into(base, first + 8, "<I", incl + 100)),
        ("record-fraction", _pack_into(base, first + 4, "<I", 2_000_000)),
        ("second-incl-huge", _pack_into(base, second + 8, "<I", 200_000)),
        ("version-9", _pack_into(base, 4, "<H", 9)),
        ("pcapng", b"\x0a\x0d\x0d\x0a" + base[4:]),
        ("header-short", base[:20]),
        ("garbage", base[:24] + np.random.default_rng(18).bytes(4000)),
        ("magic-unknown", b"\x00\x11\x22\x33" + base[4:]),
    ]
    cases += [(f"cut-record-{i}", base[: first + 16 + k]) for i, k in enumerate((3, 40, incl - 1))]
    cases += [(f"cut-header-{i}", base[: second + k]) for i, k in enumerate((1, 9, 15))]
    return cases


def _trajectory_cases() -> list[tuple[str, str, bytes]]:
    t = np.arange(5) * 0.1
    tum = "".join(f"{s:.1f} 1 2 3 0 0 0 1\n" for s in t).encode()
    kitti = "".join("1 0 0 1 0 1 0 2 0 0 1 3\n" for _ in t).encode()
    csv = b"#timestamp,p_x,p_y,p_z,q_w,q_x,q_y,q_z\n" + b"".join(
        f"{int(s * 1e9)},1,2,3,1,0,0,0\n".encode() for s in t
    )
    rng = np.random.default_rng(19)
    out = []
    for fmt, good in (("tum", tum), ("kitti", kitti), ("csv", csv)):
        lines = good.splitlines(keepends=True)
        cut = good[: good.rindex(b" " if fmt != "csv" else b",")]
        out += [
            (fmt, "garbage", rng.bytes(3000)),
            (fmt, "garbage-utf8", ("\u00e9" * 500).encode()),
            (fmt, "cut-line", cut),
            (fmt, "nan", good.replace(b"1", b"nan", 1) if fmt != "csv" else good + b"nan,1\n"),
            (fmt, "words", b"".join(lines[:-1]) + b"one two three\n"),
            (fmt, "one-huge-line", b"1 " * 20000 if fmt != "csv" else b"1," * 7 + b"\n" * 9000),
            (fmt, "comment-only", b"# nothing here\n"),
        ]
    out.append(("tum", "zero-quaternion", tum.replace(b"0 0 0 1\n", b"0 0 0 0\n", 1)))
    out.append(("tum", "columns-7", tum.replace(b" 1\n", b"\n")))
    return out


# -- the corpus ---------------------------------------------------------------------------
def hostile_files(root: Path) -> list[Hostile]:
    """Write the corpus into ``root``; one ``Hostile`` per file."""
    root = Path(root)
    root.mkdir(parents=True, exist_ok=True)
    cases: list[Hostile] = []

    def add(fmt: str, kind: str, data: bytes, suffix: str | None = None) -> None:
        path = root / f"{fmt}-{kind}{suffix or SUFFIX.get(fmt, '.' + fmt)}"
        path.write_bytes(data)
        cases.append(Hostile(path, fmt, kind))

    for kind, data in _pcd_cases():
        add("pcd", kind, data)
    for kind, data in _ply_cases():
        add("ply", kind, data)
    for kind, data in _las_cases(False):
        add("las", kind, data)
    for kind, data in _las_cases(True):
        add("laz", kind, data)
    for kind, data in _e57_cases(root):
        add("e57", kind, data)
    bases = _bag_bases(root)
    clouds = {fmt: _lying_clouds(fmt, root) for fmt in BAG_FORMATS}
    read = {fmt: {k: p.read_bytes() for k, p in c.items()} for fmt, c in clouds.items()}
    for kind, data in _ros1_cases(bases["ros1"].read_bytes(), read["ros1"]):
        add("ros1", kind, data)
    for kind, data in _mcap_cases(bases["mcap"].read_bytes(), read["mcap"]):
        add("mcap", kind, data)
    for fmt in ("ros1", "mcap"):
        for kind, data in _lying_livox(fmt, root).items():
            add(fmt, kind, data)
    cases += _ros2_dirs(root, dict(_mcap_cases(bases["mcap"].read_bytes(), {})))
    cases += _ros2_message_bombs(root)
    for kind, data in _db3_cases(bases["db3"].read_bytes()):
        add("db3", kind, data)
    for kind, data in read["db3"].items():
        add("db3", f"cloud-{kind}", data)
    for group in clouds.values():
        for p in group.values():
            p.unlink()
    for p in bases.values():
        p.unlink()
    pcap, meta = _pcap_base(root)
    for kind, data in _pcap_cases(pcap):
        add("pcap", kind, data)
        (root / f"pcap-{kind}.json").write_text(json.dumps(meta))
    for fmt, kind, data in _trajectory_cases():
        add(fmt, kind, data)
    # every format: zero bytes, random bytes under its extension, another format's magic
    others = {"pcd": b"ply\n", "ply": b"LASF", "las": b"ASTM-E57", "laz": b"\x89MCAP0\r\n"}
    for fmt in (*MAP_FORMATS, *BAG_FORMATS, "pcap", *TRAJECTORY_FORMATS):
        add(fmt, "zero-length", b"")
        if fmt not in TRAJECTORY_FORMATS:
            add(fmt, "wrong-magic", np.random.default_rng(20).bytes(4096))
            add(fmt, "other-magic", others.get(fmt, b"#ROSBAG V2.0\n") + bytes(2048))
    for p in root.glob("pcap-*.pcap"):
        (root / f"{p.stem}.json").write_text(json.dumps(meta))
    return cases


def valid_files(root: Path) -> list[Hostile]:
    """One valid file per format the corpus patches, which every reader must still read."""
    root = Path(root)
    root.mkdir(parents=True, exist_ok=True)
    out: list[Hostile] = []
    xyz = np.random.default_rng(1).uniform(-5, 5, (100, 3)).astype("<f4")
    soa = xyz.T.copy().tobytes()
    packed = _lzf_literal(soa)
    files = {
        "pcd": _pcd("binary", 100, xyz.tobytes()),
        "pcd-compressed": _pcd(
            "binary_compressed", 100, struct.pack("<II", len(packed), len(soa)) + packed
        ),
        "ply": _ply(
            "binary_little_endian",
            [("vertex", 100, ["float x", "float y", "float z"])],
            xyz.tobytes(),
        ),
        "las": _las_base(False),
        "laz": _las_base(True),
        "las14": _las_base(False, "1.4", 6),
        "e57": _e57_base(root),
    }
    for name, data in files.items():
        fmt = name.split("-")[0].replace("las14", "las")
        path = root / f"valid-{name}.{fmt}"
        path.write_bytes(data)
        out.append(Hostile(path, fmt, "valid"))
    for fmt, path in _bag_bases(root).items():
        out.append(Hostile(path, fmt, "valid"))
    base = next(p.path for p in out if p.format == "ros1")
    for compression in ("bz2", "lz4"):
        path = root / f"valid-{compression}.bag"
        path.write_bytes(_ros1_rechunk(base.read_bytes(), compression))
        out.append(Hostile(path, "ros1", f"valid-{compression}"))
    mcap = next(p.path for p in out if p.format == "mcap")
    for compression in ("zstd", "lz4"):
        path = root / f"valid-{compression}.mcap"
        path.write_bytes(_mcap_unsummarised(mcap.read_bytes(), compression))
        out.append(Hostile(path, "mcap", f"valid-{compression}"))
    pcap, meta = _pcap_base(root)
    (root / "valid.pcap").write_bytes(pcap)
    (root / "valid.json").write_text(json.dumps(meta))
    out.append(Hostile(root / "valid.pcap", "pcap", "valid"))
    (root / "valid.tum").write_text("".join(f"{t:.1f} 1 2 3 0 0 0 1\n" for t in range(5)))
    out.append(Hostile(root / "valid.tum", "tum", "valid"))
    return out


def mutated(data: bytes, seed: int) -> bytes:
    """``data`` with 1-8 bytes overwritten, mostly in its first 4 kB (where headers are)."""
    import random

    rng = random.Random(seed)
    out = bytearray(data)
    for _ in range(rng.randint(1, 8)):
        end = min(len(out), 4096) if rng.random() < 0.8 else len(out)
        out[rng.randrange(end)] = rng.randrange(256) if rng.random() < 0.5 else 0xFF
    return bytes(out)


# -- the entry points ---------------------------------------------------------------------
def _read_map(path: Path) -> object:
    from paloc.io.map_loader import load_map

    return load_map(path)


def _read_bag(path: Path) -> object:
    from paloc.io.bag_reader import SequenceReader

    with SequenceReader(path, require_lidar=False) as reader:
        info = reader.checks(reader.info())
        if reader.lidar_topic is None:
            raise AssertionError(f"{path}: opened without a LiDAR topic")
        scans = sum(1 for _ in reader.scans())
        reader.imu()
    return info, scans


def _read_pcap(path: Path) -> object:
    from paloc.io.ouster_info import describe_pcap
    from paloc.io.ouster_metadata import OusterMetadata
    from paloc.io.ouster_pcap import find_metadata
    from paloc.io.pcap_file import check_pcap

    check_pcap(path)
    info = describe_pcap(path, OusterMetadata.load(find_metadata(path)))
    if not info.sweeps:
        raise AssertionError(f"{path}: read as a pcap without sweeps")
    return info


def _read_trajectory(path: Path) -> object:
    from paloc.io.trajectory_io import read_trajectory

    return read_trajectory(path)


READERS: dict[str, Callable[[Path], object]] = {
    **dict.fromkeys(MAP_FORMATS, _read_map),
    **dict.fromkeys((*BAG_FORMATS, *DIR_FORMATS), _read_bag),
    "pcap": _read_pcap,
    **dict.fromkeys(TRAJECTORY_FORMATS, _read_trajectory),
}


def refuse(case: Hostile) -> str:
    """The one-line reason the case's reader refuses it; AssertionError if it reads it."""
    from paloc.errors import PalocError

    try:
        READERS[case.format](case.path)
    except PalocError as error:
        cause: BaseException | None = error
        while cause is not None:  # refused because an allocation failed is not refused early
            if isinstance(cause, MemoryError):
                raise AssertionError(f"{case.path} ({case.kind}): MemoryError: {error}") from None
            cause = cause.__cause__ or cause.__context__
        return str(error)
    raise AssertionError(f"{case.path} ({case.kind}) was read, not refused")
