"""Load a prior map (PCD, PLY, LAS/LAZ, E57) as float64 points, optionally cropped and voxelized.

One reader per format, each checking the header against the file before its library trusts
it: ``map_pcd_ply`` (open3d), ``map_las`` (laspy), ``map_e57`` (pye57); this module picks one
by suffix and does what is common to all (non-finite rows, crop, voxel, precision).
Coordinates stay float64 end to end, since survey maps are often in UTM (1e6 m) where float32
would lose centimetres: PCD/PLY double fields are read as such, LAS integers with their scale
and offset, and a map stored in float32 far from zero gets a warning that names the precision
it has there.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from paloc.errors import ConfigError, InputFileError
from paloc.io.local_origin import float32_step, local_origin
from paloc.io.map_e57 import read_e57
from paloc.io.map_las import read_las
from paloc.io.map_pcd_ply import read_pcd_ply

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


def _read_points(path: Path, fmt: str) -> tuple[np.ndarray, str, str, float | None]:
    """(points float64, format label, how the file stores coordinates, its fixed step if any)."""
    if fmt in ("pcd", "ply"):
        return *read_pcd_ply(path, fmt), None
    if fmt in ("las", "laz"):
        points, storage, step = read_las(path)
        return points, fmt, storage, step
    return read_e57(path), fmt, "float64", None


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
