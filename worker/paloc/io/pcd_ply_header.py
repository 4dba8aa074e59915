"""The header of a PCD or PLY map, checked against the file before open3d reads it.

open3d reads PCD (ascii, binary, binary_compressed) and PLY, but on a bad file it only logs a
warning and returns an empty cloud, pads a truncated one with zeros, and allocates for as
many points as a header declares. So the header is parsed here first (``pcd_header``,
``ply_header``), which tells an empty map apart from a file that is not a point cloud, and
``check_complete`` checks that the data the header declares is in the file.
"""

from __future__ import annotations

import struct
from dataclasses import dataclass
from pathlib import Path

from paloc.errors import InputFileError


@dataclass
class CloudLayout:
    """What a PCD/PLY header promises: encoding, point count, where the data starts and the
    bytes per point (None when not fixed), so that truncation can be detected up front."""

    kind: str  # ascii / binary / binary_compressed
    count: int
    data_offset: int
    point_size: int | None
    min_bytes: int = 0  # binary: the least the data can take (every element of a PLY)
    rows: int = 0  # ascii: the lines of data the header declares (every element of a PLY)


PLY_SIZES = {
    "char": 1,
    "uchar": 1,
    "int8": 1,
    "uint8": 1,
    "short": 2,
    "ushort": 2,
    "int16": 2,
    "uint16": 2,
    "int": 4,
    "uint": 4,
    "int32": 4,
    "uint32": 4,
    "float": 4,
    "float32": 4,
    "double": 8,
    "float64": 8,
}


def pcd_header(path: Path) -> CloudLayout:
    """The layout of a PCD header; error if it is not a PCD point cloud."""
    keys: dict[str, list[str]] = {}
    with path.open("rb") as f:
        for _ in range(64):
            raw = f.readline(4096)
            if not raw:
                break
            line = raw.decode("ascii", errors="replace").strip()
            if not line or line.startswith("#"):
                continue
            key, *vals = line.split()
            keys[key.upper()] = vals
            if key.upper() == "DATA":
                break
        offset = f.tell()
    if "DATA" not in keys or "FIELDS" not in keys:
        raise InputFileError(path, "not a PCD point cloud (no FIELDS/DATA header)")
    if not {"x", "y", "z"} <= set(keys["FIELDS"]):
        raise InputFileError(path, f"PCD has no x/y/z fields (fields: {keys['FIELDS']})")
    try:
        if "POINTS" in keys:
            points = int(keys["POINTS"][0])
        else:
            points = int(keys["WIDTH"][0]) * int(keys["HEIGHT"][0])
        sizes = [int(v) for v in keys.get("SIZE", [])]
        counts = [int(v) for v in keys.get("COUNT", ["1"] * len(sizes))]
    except (KeyError, IndexError, ValueError):
        raise InputFileError(path, "PCD header has no valid POINTS/WIDTH/HEIGHT/SIZE") from None
    kind = keys["DATA"][0].lower() if keys["DATA"] else ""
    if kind not in ("ascii", "binary", "binary_compressed"):
        raise InputFileError(path, f"PCD DATA kind {kind!r} is not ascii/binary/binary_compressed")
    if "POINTS" in keys and "WIDTH" in keys and "HEIGHT" in keys:
        try:
            area = int(keys["WIDTH"][0]) * int(keys["HEIGHT"][0])
        except (IndexError, ValueError):
            raise InputFileError(path, "PCD header has no valid WIDTH/HEIGHT") from None
        if area != points:  # as PCL refuses it
            raise InputFileError(
                path,
                f"PCD header's WIDTH x HEIGHT ({area}) differs from its POINTS ({points})",
            )
    if points < 0 or any(v < 1 for v in sizes + counts):
        raise InputFileError(path, "PCD header has a negative POINTS or a SIZE/COUNT below 1")
    if kind != "ascii" and not (len(sizes) == len(counts) == len(keys["FIELDS"])):
        raise InputFileError(
            path,
            f"PCD header has {len(keys['FIELDS'])} FIELDS but {len(sizes)} SIZE and "
            f"{len(counts)} COUNT values",
        )
    size = sum(a * b for a, b in zip(sizes, counts, strict=False)) if sizes else None
    return CloudLayout(kind, points, offset, size, points * (size or 0), points)


def ply_header(path: Path) -> CloudLayout:
    """The layout of a PLY header's vertex element; error if it is not a PLY with vertices."""
    lines: list[list[str]] = []
    with path.open("rb") as f:
        if f.readline(16).strip() != b"ply":
            raise InputFileError(path, "not a PLY file (missing 'ply' magic)")
        for _ in range(1024):
            raw = f.readline(4096)
            lines.append(raw.decode("ascii", errors="replace").split())
            if not raw or lines[-1][:1] == ["end_header"]:
                break
        offset = f.tell()
    kind = next((ln[1] for ln in lines if ln[:1] == ["format"] and len(ln) > 1), "")
    elements = [i for i, ln in enumerate(lines) if ln[:1] == ["element"]]
    vertex = next((i for i in elements if lines[i][1:2] == ["vertex"]), None)
    if vertex is None or len(lines[vertex]) < 3 or not lines[vertex][2].isdigit():
        raise InputFileError(path, "PLY has no vertex element")
    rows = min_bytes = 0
    for start, end in zip(elements, [*elements[1:], len(lines)], strict=True):
        if len(lines[start]) < 3 or not lines[start][2].isdigit():
            raise InputFileError(path, f"PLY element line {' '.join(lines[start])!r} has no count")
        props = [ln for ln in lines[start + 1 : end] if ln[:1] == ["property"] and len(ln) > 2]
        # the least one element takes in binary: its fixed fields and each list's count
        least = sum(PLY_SIZES.get(p[2] if p[1] == "list" else p[1], 1) for p in props)
        rows += int(lines[start][2])
        min_bytes += int(lines[start][2]) * least
    end = next((i for i in elements if i > vertex), len(lines))
    props = [ln for ln in lines[vertex + 1 : end] if ln[:1] == ["property"] and len(ln) > 2]
    fixed = all(p[1] in PLY_SIZES for p in props)
    size = sum(PLY_SIZES[p[1]] for p in props) if fixed and props else None
    return CloudLayout(
        "ascii" if kind == "ascii" else "binary",
        int(lines[vertex][2]),
        offset,
        size,
        min_bytes,
        rows,
    )


def check_complete(path: Path, layout: CloudLayout, what: str) -> None:
    """Truncated files: open3d pads them with zeros or stops early, with only a warning; and
    a header declaring more than the file holds would have it allocate for that many."""
    have = path.stat().st_size
    if layout.kind == "binary":
        need = layout.data_offset + layout.min_bytes
        if layout.point_size is None and what == "PCD":
            raise InputFileError(path, "PCD header has no SIZE for its binary data")
        if have < need:
            raise InputFileError(
                path,
                f"truncated {what}: header declares {layout.count} points "
                f"({need} bytes), the file has {have}",
            )
    elif layout.kind == "binary_compressed":
        _check_pcd_compressed(path, layout, have)
    elif layout.kind == "ascii":
        with path.open("rb") as f:
            f.seek(layout.data_offset)
            lines = sum(chunk.count(b"\n") for chunk in iter(lambda: f.read(1 << 24), b""))
            f.seek(max(layout.data_offset, have - 1))
            lines += int(f.read(1) not in (b"\n", b""))
        if lines < layout.rows:
            others = layout.rows - layout.count
            also = f" and {others} other elements" if others else ""
            raise InputFileError(
                path,
                f"truncated {what}: header declares {layout.count} points{also}, "
                f"the file has {lines} lines of data",
            )


LZF_MAX_RATIO = 100  # an LZF back-reference of 3 bytes copies at most 264


def _check_pcd_compressed(path: Path, layout: CloudLayout, have: int) -> None:
    """binary_compressed PCD: ``<u4 compressed size> <u4 uncompressed size>`` then LZF data;
    both sizes checked against the file and the header before anything is decompressed."""
    if layout.point_size is None:
        raise InputFileError(path, "PCD header has no SIZE for its binary_compressed data")
    with path.open("rb") as f:
        f.seek(layout.data_offset)
        raw = f.read(8)
    if len(raw) < 8:
        raise InputFileError(path, "truncated PCD: no compressed/uncompressed sizes after DATA")
    packed, unpacked = struct.unpack("<II", raw)
    expect = layout.count * layout.point_size
    there = have - layout.data_offset - 8
    if packed > there:
        raise InputFileError(
            path, f"truncated PCD: compressed size {packed} bytes, the file has {there}"
        )
    if unpacked != expect:
        raise InputFileError(
            path,
            f"corrupt PCD: uncompressed size {unpacked} bytes, the header's {layout.count} "
            f"points of {layout.point_size} bytes take {expect}",
        )
    if unpacked > LZF_MAX_RATIO * packed + 1024:
        raise InputFileError(
            path,
            f"corrupt PCD: {packed} compressed bytes cannot expand to {unpacked} "
            f"(LZF expands at most {LZF_MAX_RATIO}x)",
        )
