"""Load a prior map (PCD, PLY, LAS/LAZ, E57) as float64 points, optionally cropped and voxelized.

open3d reads PCD (ascii, binary, binary_compressed) and PLY, but on a bad file it only logs a
warning and returns an empty cloud; so the header is checked here first, which tells an empty
map apart from a file that is not a point cloud. Coordinates stay float64 end to end, since
survey maps are often in UTM (1e6 m) where float32 would lose centimetres: PCD/PLY double
fields are read as such, LAS integers with their scale and offset (laspy), and a map stored
in float32 far from zero gets a warning that names the precision it has there.
"""

from __future__ import annotations

import struct
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from paloc.errors import ConfigError, InputFileError
from paloc.io.las_header import check_las_header
from paloc.io.local_origin import float32_step, local_origin

FORMATS = {".pcd": "pcd", ".ply": "ply", ".las": "las", ".laz": "laz", ".e57": "e57"}


@dataclass
class MapInfo:
    """Summary of a loaded map (after dropping non-finite rows, crop and voxel)."""

    path: str
    format: str  # pcd-ascii / pcd-binary / pcd-binary_compressed / ply / las / laz / e57
    count: int
    extent_min: tuple[float, float, float]
    extent_max: tuple[float, float, float]
    dropped: int = 0  # rows with NaN/inf coordinates
    source_count: int = 0  # points in the file
    voxel: float | None = None
    storage: str = "float64"  # how the file stores coordinates: float32 / float64 / LAS scale
    resolution_m: float = 0.0  # coordinate step at the largest |coordinate| of the map
    warnings: list[str] = field(default_factory=list)
    # where runs and map metrics put their working frame (paloc.io.local_origin)
    local_origin: tuple[float, float, float] = (0.0, 0.0, 0.0)

    @property
    def size(self) -> tuple[float, float, float]:
        lo, hi = np.asarray(self.extent_min), np.asarray(self.extent_max)
        return tuple(float(v) for v in hi - lo)

    def to_dict(self) -> dict:
        out = asdict(self)
        out["size"] = self.size
        return out


@dataclass
class PointMap:
    points: np.ndarray  # (N, 3) float64, map frame
    info: MapInfo

    def __len__(self) -> int:
        return int(self.points.shape[0])


def _format(path: Path) -> str:
    if not path.exists():
        raise InputFileError(path, "no such file")
    if path.is_dir():
        raise InputFileError(path, "is a directory, expected a point cloud file")
    fmt = FORMATS.get(path.suffix.lower())
    if fmt is None:
        raise InputFileError(
            path, f"unknown map format {path.suffix!r}; expected one of {sorted(FORMATS)}"
        )
    if path.stat().st_size == 0:
        raise InputFileError(path, "empty file")
    return fmt


@dataclass
class _Layout:
    """What a PCD/PLY header promises: encoding, point count, where the data starts and the
    bytes per point (None when not fixed), so that truncation can be detected up front."""

    kind: str  # ascii / binary / binary_compressed
    count: int
    data_offset: int
    point_size: int | None
    min_bytes: int = 0  # binary: the least the data can take (every element of a PLY)
    rows: int = 0  # ascii: the lines of data the header declares (every element of a PLY)


_PLY_SIZES = {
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


def _pcd_header(path: Path) -> _Layout:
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
    return _Layout(kind, points, offset, size, points * (size or 0), points)


def _ply_header(path: Path) -> _Layout:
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
        least = sum(_PLY_SIZES.get(p[2] if p[1] == "list" else p[1], 1) for p in props)
        rows += int(lines[start][2])
        min_bytes += int(lines[start][2]) * least
    end = next((i for i in elements if i > vertex), len(lines))
    props = [ln for ln in lines[vertex + 1 : end] if ln[:1] == ["property"] and len(ln) > 2]
    fixed = all(p[1] in _PLY_SIZES for p in props)
    size = sum(_PLY_SIZES[p[1]] for p in props) if fixed and props else None
    return _Layout(
        "ascii" if kind == "ascii" else "binary",
        int(lines[vertex][2]),
        offset,
        size,
        min_bytes,
        rows,
    )


def _check_complete(path: Path, layout: _Layout, what: str) -> None:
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


def _check_pcd_compressed(path: Path, layout: _Layout, have: int) -> None:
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


def _first_line(err: BaseException) -> str:
    """The first line of a library's error (libE57 appends a multi-line debug dump)."""
    return next((ln.strip() for ln in str(err).splitlines() if ln.strip()), type(err).__name__)


def _read_open3d(path: Path) -> tuple[np.ndarray, str]:
    """Positions via open3d's tensor reader (the legacy one returns zeros for some binary
    PCDs with mixed field sizes; the tensor one keeps double fields double), and their type."""
    import open3d as o3d

    try:
        with o3d.utility.VerbosityContextManager(o3d.utility.VerbosityLevel.Error):
            cloud = o3d.t.io.read_point_cloud(str(path))
    except (UnicodeDecodeError, RuntimeError, ValueError) as err:  # a corrupt header's bytes
        kind = path.suffix[1:].upper()
        raise InputFileError(path, f"corrupt {kind}: {_first_line(err)}") from None
    if "positions" not in cloud.point:
        return np.zeros((0, 3)), "float64"
    positions = cloud.point.positions.numpy()
    return positions.astype(np.float64, copy=False), str(positions.dtype)


def _read_las(path: Path) -> tuple[np.ndarray, str, float]:
    import laspy
    import lazrs

    check_las_header(path)  # before laspy, which trusts every count of the header
    try:
        las = laspy.read(path)
    except (laspy.errors.LaspyException, lazrs.LazrsError, ValueError, OSError, EOFError) as err:
        raise InputFileError(
            path, f"truncated or corrupt LAS/LAZ file: {_first_line(err)}"
        ) from None
    scales, offsets = las.header.scales, las.header.offsets
    storage = (
        f"int32 x scale {'/'.join(f'{v:g}' for v in scales)} m + offset "
        f"{'/'.join(f'{v:g}' for v in offsets)} m"
    )
    # x/y/z are the integers times scale plus offset, in float64
    xyz = np.column_stack([np.asarray(las.x), np.asarray(las.y), np.asarray(las.z)])
    return xyz, storage, float(max(scales))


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


def _read_e57(path: Path) -> np.ndarray:
    import pye57

    size = _check_e57_header(path)  # first: libE57 prints a debug dump on bad files
    try:
        e57 = pye57.E57(str(path))
    except Exception as err:  # libE57 raises its own exception types only
        raise InputFileError(path, f"not a readable E57 file: {_first_line(err)}") from None
    try:
        parts = []
        for i in range(e57.scan_count):
            try:
                count = int(e57.get_header(i).point_count)
            except Exception as err:  # noqa: BLE001 - libE57's own exception types
                raise InputFileError(path, f"not a readable E57 file: {_first_line(err)}") from None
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
                raise InputFileError(path, f"corrupt E57 scan {i}: {_first_line(err)}") from None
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


E57_PAGE = 1024
E57_POINTS_PER_BYTE = 8  # a point takes at least one bit (x, y, z bit-packed)


def _check_e57_header(path: Path) -> int:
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


def _read_points(path: Path, fmt: str) -> tuple[np.ndarray, str, str, float | None]:
    """(points float64, format label, how the file stores coordinates, its fixed step if any)."""
    if fmt in ("pcd", "ply"):
        what = fmt.upper()
        layout = _pcd_header(path) if fmt == "pcd" else _ply_header(path)
        if layout.count == 0:
            raise InputFileError(path, f"map has no points ({what} header declares 0)")
        _check_complete(path, layout, what)
        points, storage = _read_open3d(path)
        if len(points) == 0:
            raise InputFileError(
                path, f"corrupt {what}: header declares {layout.count} points, none read"
            )
        label = f"pcd-{layout.kind}" if fmt == "pcd" else "ply"
        return points, label, storage, None
    if fmt in ("las", "laz"):
        points, storage, step = _read_las(path)
        return points, fmt, storage, step
    return _read_e57(path), fmt, "float64", None


def _crop_box(crop: Any) -> tuple[np.ndarray, np.ndarray]:
    arr = np.asarray(crop, dtype=np.float64).reshape(-1)
    if arr.size != 6 or not np.all(np.isfinite(arr)):
        raise ConfigError("crop", f"expected 6 numbers (xmin ymin zmin xmax ymax zmax), got {crop}")
    lo, hi = arr[:3], arr[3:]
    if np.any(hi <= lo):
        raise ConfigError("crop", f"box max {hi.tolist()} must exceed min {lo.tolist()}")
    return lo, hi


def voxel_downsample(points: np.ndarray, voxel: float) -> np.ndarray:
    """Centroid per voxel (open3d), keeping float64."""
    import open3d as o3d

    cloud = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(points))
    return np.asarray(cloud.voxel_down_sample(float(voxel)).points, dtype=np.float64)


def load_map(path: str | Path, voxel: float | None = None, crop: Any = None) -> PointMap:
    """Points (N, 3) float64 of a map file; ``crop`` = (xmin, ymin, zmin, xmax, ymax, zmax)
    is applied before ``voxel`` (m) downsampling. Non-finite rows are dropped and counted."""
    path = Path(path)
    fmt = _format(path)
    if voxel is not None and not (np.isfinite(voxel) and voxel > 0):
        raise ConfigError("voxel", f"must be a positive size in metres, got {voxel}")
    points, kind, storage, step = _read_points(path, fmt)
    source_count = len(points)
    if source_count == 0:
        raise InputFileError(path, "map has no points")
    finite = np.isfinite(points).all(axis=1)
    dropped = int(source_count - np.count_nonzero(finite))
    if dropped:
        points = points[finite]
    if len(points) == 0:
        raise InputFileError(path, f"map has no finite points ({dropped} NaN/inf rows)")
    if crop is not None:
        lo, hi = _crop_box(crop)
        inside = np.all((points >= lo) & (points <= hi), axis=1)
        points = points[inside]
        if len(points) == 0:
            raise ConfigError("crop", f"no point of {path} lies inside the crop box")
    if voxel is not None:
        points = voxel_downsample(points, voxel)
    points = np.ascontiguousarray(points, dtype=np.float64)
    resolution, warnings = _precision(path, points, storage, step)
    info = MapInfo(
        path=str(path),
        format=kind,
        count=len(points),
        extent_min=tuple(float(v) for v in points.min(axis=0)),
        extent_max=tuple(float(v) for v in points.max(axis=0)),
        dropped=dropped,
        source_count=source_count,
        voxel=voxel,
        storage=storage,
        resolution_m=resolution,
        warnings=warnings,
        local_origin=tuple(float(v) for v in local_origin(points)),
    )
    return PointMap(points, info)


def _precision(
    path: Path, points: np.ndarray, storage: str, step: float | None
) -> tuple[float, list[str]]:
    """The coordinate step at the map's largest coordinate, and a warning when float32
    storage makes it coarser than a millimetre (a ground truth is meant to be that precise)."""
    far = float(np.abs(points).max())
    if storage == "float32":
        step = float32_step(far)
        if step > 1e-3:
            return step, [
                f"{path}: coordinates are stored as float32 and reach {far:.0f} m, where "
                f"float32 steps are {step * 1e3:.0f} mm: the map is no more precise than "
                "that (store it as float64, or shifted near zero)"
            ]
        return step, []
    if step is not None:  # LAS: the scale is the step everywhere
        return step, []
    return float(np.spacing(far)), []


def map_info(path: str | Path) -> MapInfo:
    """Summary of a map file at full resolution (what ``paloc inspect`` prints)."""
    return load_map(path).info


def is_map_path(path: str | Path) -> bool:
    """True if the suffix is a map format this module reads."""
    return Path(path).suffix.lower() in FORMATS
