"""The prior map's structure on disk: built once per map, reused by every later run on it.

Building it (reading the file, voxel grid, normals, which points are planar) is the part of a
run that grows with the map: seconds for a few million points, a minute for fifty. What a run
needs afterwards is small (the downsampled points, their normals and planarity, the map's
local origin), so it is stored in a directory named by the sha256 of the map file and the
parameters that built it. Arrays are stored exactly as built (float64, the same layout), so a
run from the cache gives the same trajectory, bit for bit, as a run that built it.

Where: ``$PALOC_MAP_CACHE`` (``off`` disables it), else ``~/.cache/paloc/maps``. The cache
keeps at most ``$PALOC_MAP_CACHE_GB`` (default 20) GB and drops the least recently used map.
A damaged entry is rebuilt, never trusted: every file is checked when read.
"""

from __future__ import annotations

import hashlib
import json
import logging
import os
import shutil
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from paloc.core.arrays import BoolArray, FloatArray
from paloc.core.cache_root import cache_root
from paloc.engine.config import MapFactorConfig

log = logging.getLogger(__name__)

FORMAT = 2  # bump when what is stored, or how it is built, changes
ARRAYS = ("cloud_points", "cloud_normals", "has_normal", "plane_spread")


@dataclass
class MapStructure:
    """What a run keeps of the prior map (the arrays as ``PriorMap`` builds them)."""

    cloud_points: FloatArray  # (M, 4) float64: small_gicp's homogeneous layout
    cloud_normals: FloatArray  # (M, 4) float64
    has_normal: BoolArray  # (M,) bool
    plane_spread: FloatArray  # (M, 2) float64: thickness and width of each neighbourhood
    noise: float  # the map's own noise (PriorMap.noise)
    origin: FloatArray  # (3,) the map's local origin (map frame)
    raw_points: int  # points in the file
    warnings: list[str]


def cache_dir() -> Path | None:
    """The cache's directory, or None when ``PALOC_MAP_CACHE=off``."""
    return cache_root()


def file_sha256(path: Path, root: Path | None = None) -> str:
    """sha256 of the file's bytes (0.5 GB/s here); remembered in the cache by path, size,
    inode and modification time, so an unchanged map is hashed once."""
    st = path.stat()
    stamp = f"{path.resolve()}|{st.st_size}|{st.st_ino}|{st.st_mtime_ns}"
    memo = root / "hashes" / (hashlib.sha256(stamp.encode()).hexdigest()[:32]) if root else None
    if memo is not None and memo.is_file():
        digest = memo.read_text().strip()
        if len(digest) == 64:
            return digest
    with path.open("rb") as f:
        digest = hashlib.file_digest(f, "sha256").hexdigest()
    if memo is not None:
        try:
            memo.parent.mkdir(parents=True, exist_ok=True)
            tmp = memo.with_suffix(f".{os.getpid()}")
            tmp.write_text(digest)
            tmp.replace(memo)
        except OSError:
            pass
    return digest


def cache_key(map_path: Path, mc: MapFactorConfig, root: Path | None = None) -> str:
    """sha256 of the file's bytes and of everything that shapes the structure."""
    params = {
        "format": FORMAT,
        "file": file_sha256(map_path, root),
        "map_voxel": mc.map_voxel,
        "normal_neighbors": mc.normal_neighbors,
        "max_thickness_ratio": mc.max_thickness_ratio,
        "noise_multiple": mc.noise_multiple,
    }
    return hashlib.sha256(json.dumps(params, sort_keys=True).encode()).hexdigest()[:32]


def load(root: Path, key: str) -> MapStructure | None:
    """The stored structure, or None when there is none or it is damaged (then removed)."""
    entry = root / key
    if not (entry / "meta.json").is_file():
        return None
    try:
        meta = json.loads((entry / "meta.json").read_text())
        arrays = {name: np.load(entry / f"{name}.npy", allow_pickle=False) for name in ARRAYS}
        rows = {len(a) for a in arrays.values()}
        if meta.get("format") != FORMAT or rows != {meta["rows"]}:
            raise ValueError(f"rows {sorted(rows)} != {meta.get('rows')}")
        os.utime(entry / "meta.json")  # recently used: kept longest
    except (OSError, ValueError, KeyError, json.JSONDecodeError) as error:
        log.warning("map cache entry %s is damaged (%s); rebuilding it", entry, error)
        shutil.rmtree(entry, ignore_errors=True)
        return None
    return MapStructure(
        **arrays,
        noise=float(meta["noise"]),
        origin=np.asarray(meta["origin"], dtype=np.float64),
        raw_points=int(meta["raw_points"]),
        warnings=list(meta["warnings"]),
    )


def store(root: Path, key: str, structure: MapStructure, limit_gb: float | None = None) -> None:
    """Write the entry next to its final place, then rename it there (readers never see half
    an entry); a full disk or a read-only cache only costs the next run the build."""
    try:
        root.mkdir(parents=True, exist_ok=True)
        tmp = Path(tempfile.mkdtemp(prefix=f".{key}.", dir=root))
        for name in ARRAYS:
            np.save(tmp / f"{name}.npy", getattr(structure, name), allow_pickle=False)
        meta = {
            "format": FORMAT,
            "rows": len(structure.has_normal),
            "noise": structure.noise,
            "origin": structure.origin.tolist(),
            "raw_points": structure.raw_points,
            "warnings": structure.warnings,
            "created": time.time(),
        }
        (tmp / "meta.json").write_text(json.dumps(meta))
        try:
            tmp.rename(root / key)
        except OSError:  # another run stored the same map first
            shutil.rmtree(tmp, ignore_errors=True)
        evict(root, limit_gb)
    except OSError as error:
        log.warning("map cache %s not written (%s)", root, error)


def _entry_bytes(entry: Path) -> int:
    return sum(f.stat().st_size for f in entry.iterdir() if f.is_file())


def evict(root: Path, limit_gb: float | None = None) -> None:
    """Drop the least recently used entries until the cache fits its limit."""
    if limit_gb is None:
        limit_gb = float(os.environ.get("PALOC_MAP_CACHE_GB", "20"))
    entries = [e for e in root.iterdir() if (e / "meta.json").is_file()]  # not hashes/
    entries.sort(key=lambda e: (e / "meta.json").stat().st_mtime, reverse=True)
    total = 0
    for entry in entries:
        total += _entry_bytes(entry)
        if total > limit_gb * 1e9:
            shutil.rmtree(entry, ignore_errors=True)
