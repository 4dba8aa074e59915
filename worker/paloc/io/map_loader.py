"""Load a prior map (PCD, PLY, LAS/LAZ, E57) as float64 points, optionally cropped and voxelized.

open3d reads PCD (ascii, binary, binary_compressed) and PLY, but on a bad file it only logs a
warning and returns an empty cloud; so the header is checked here first, which tells an empty
map apart from a file that is not a point cloud. Coordinates stay float64 end to end, since
survey maps are often in UTM (1e6 m) where float32 would lose centimetres.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np

from paloc.errors import ConfigError, InputFileError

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


def _pcd_header(path: Path) -> tuple[str, int]:
    """(DATA kind, POINTS) of a PCD header; error if it is not a PCD point cloud."""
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
    if "DATA" not in keys or "FIELDS" not in keys:
        raise InputFileError(path, "not a PCD point cloud (no FIELDS/DATA header)")
    if not {"x", "y", "z"} <= set(keys["FIELDS"]):
        raise InputFileError(path, f"PCD has no x/y/z fields (fields: {keys['FIELDS']})")
    try:
        if "POINTS" in keys:
            points = int(keys["POINTS"][0])
        else:
            points = int(keys["WIDTH"][0]) * int(keys["HEIGHT"][0])
    except (KeyError, IndexError, ValueError):
        raise InputFileError(path, "PCD header has no valid POINTS/WIDTH/HEIGHT") from None
    kind = keys["DATA"][0].lower() if keys["DATA"] else ""
    if kind not in ("ascii", "binary", "binary_compressed"):
        raise InputFileError(path, f"PCD DATA kind {kind!r} is not ascii/binary/binary_compressed")
    return kind, points


def _ply_vertices(path: Path) -> int:
    """Vertex count of a PLY header; error if it is not a PLY with vertices."""
    with path.open("rb") as f:
        if f.readline(16).strip() != b"ply":
            raise InputFileError(path, "not a PLY file (missing 'ply' magic)")
        for _ in range(256):
            line = f.readline(4096).decode("ascii", errors="replace").split()
            if not line:
                continue
            if line[:2] == ["element", "vertex"] and len(line) > 2 and line[2].isdigit():
                return int(line[2])
            if line[0] == "end_header":
                break
    raise InputFileError(path, "PLY has no vertex element")


def _read_open3d(path: Path) -> np.ndarray:
    """Positions via open3d's tensor reader (the legacy one returns zeros for some binary
    PCDs with mixed field sizes)."""
    import open3d as o3d

    with o3d.utility.VerbosityContextManager(o3d.utility.VerbosityLevel.Error):
        cloud = o3d.t.io.read_point_cloud(str(path))
    if "positions" not in cloud.point:
        return np.zeros((0, 3))
    return cloud.point.positions.numpy().astype(np.float64, copy=False)


def _read_las(path: Path) -> np.ndarray:
    import laspy

    try:
        las = laspy.read(path)
    except (laspy.errors.LaspyException, ValueError, OSError, EOFError) as err:
        raise InputFileError(path, f"not a readable LAS/LAZ file: {err}") from None
    return np.column_stack([np.asarray(las.x), np.asarray(las.y), np.asarray(las.z)])


def _read_e57(path: Path) -> np.ndarray:
    import pye57

    with path.open("rb") as f:
        if f.read(8) != b"ASTM-E57":  # checked first: libE57 prints a debug dump on bad files
            raise InputFileError(path, "not an E57 file (missing ASTM-E57 signature)")
    try:
        e57 = pye57.E57(str(path))
    except Exception as err:  # libE57 raises its own exception types only
        raise InputFileError(path, f"not a readable E57 file: {err}") from None
    try:
        parts = []
        for i in range(e57.scan_count):
            data = e57.read_scan(i, ignore_missing_fields=True, transform=True)
            parts.append(
                np.column_stack([data["cartesianX"], data["cartesianY"], data["cartesianZ"]])
            )
    finally:
        e57.close()
    return np.concatenate(parts).astype(np.float64) if parts else np.zeros((0, 3))


def _read_points(path: Path, fmt: str) -> tuple[np.ndarray, str]:
    if fmt == "pcd":
        kind, declared = _pcd_header(path)
        if declared == 0:
            raise InputFileError(path, "map has no points (PCD POINTS 0)")
        points = _read_open3d(path)
        if len(points) == 0:
            raise InputFileError(path, f"corrupt PCD: header declares {declared} points, none read")
        return points, f"pcd-{kind}"
    if fmt == "ply":
        declared = _ply_vertices(path)
        if declared == 0:
            raise InputFileError(path, "map has no points (PLY with 0 vertices)")
        points = _read_open3d(path)
        if len(points) == 0:
            raise InputFileError(
                path, f"corrupt PLY: header declares {declared} vertices, none read"
            )
        return points, "ply"
    if fmt in ("las", "laz"):
        return _read_las(path), fmt
    return _read_e57(path), fmt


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
    points, kind = _read_points(path, fmt)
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
    info = MapInfo(
        path=str(path),
        format=kind,
        count=len(points),
        extent_min=tuple(float(v) for v in points.min(axis=0)),
        extent_max=tuple(float(v) for v in points.max(axis=0)),
        dropped=dropped,
        source_count=source_count,
        voxel=voxel,
    )
    return PointMap(points, info)


def map_info(path: str | Path) -> MapInfo:
    """Summary of a map file at full resolution (what ``paloc inspect`` prints)."""
    return load_map(path).info


def is_map_path(path: str | Path) -> bool:
    """True if the suffix is a map format this module reads."""
    return Path(path).suffix.lower() in FORMATS
