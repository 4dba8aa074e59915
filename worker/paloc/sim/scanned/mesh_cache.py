"""The meshes of scanned worlds on disk: Poisson on 1e5-1e6 points takes seconds to a minute.

An entry is named by the sha256 of the point file, the meshing parameters and the open3d
version (its Poisson is what made the mesh), and lives in ``scanned-meshes/`` under the root
the prior maps' structures use (``paloc.engine.map_cache``: ``$PALOC_MAP_CACHE``, else
``~/.cache/paloc/maps``); that cache's eviction only counts its own entries, so meshes stay
until removed by hand. ``PALOC_MAP_CACHE=off`` builds the mesh every time. Entries are written
next to their place and renamed into it, and a damaged one is rebuilt.
"""

from __future__ import annotations

import hashlib
import json
import logging
import shutil
import tempfile
from pathlib import Path

import numpy as np

from paloc.core.cache_root import cache_root
from paloc.sim.scanned.mesh import MeshParams, ScanMesh, build_mesh

log = logging.getLogger(__name__)

FORMAT = 1  # bump when what is stored, or how a mesh is made, changes
SUBDIR = "scanned-meshes"


def mesh_cache_dir() -> Path | None:
    """Where meshes are kept (beside the prior maps' structures), or None when
    ``PALOC_MAP_CACHE=off``."""
    root = cache_root()
    return None if root is None else root / SUBDIR


def mesh_key(file_sha256: str, params: MeshParams) -> str:
    import open3d as o3d

    blob = {
        "format": FORMAT,
        "file": file_sha256,
        "params": params.to_dict(),
        "open3d": o3d.__version__,
    }
    return hashlib.sha256(json.dumps(blob, sort_keys=True).encode()).hexdigest()[:32]


def load_mesh(root: Path, key: str) -> ScanMesh | None:
    entry = root / key
    if not (entry / "meta.json").is_file():
        return None
    try:
        meta = json.loads((entry / "meta.json").read_text())
        v = np.load(entry / "vertices.npy", allow_pickle=False)
        t = np.load(entry / "triangles.npy", allow_pickle=False)
        info = meta["info"]
        if meta.get("format") != FORMAT or (len(v), len(t)) != (
            info["vertices"],
            info["triangles"],
        ):
            raise ValueError("counts differ from meta.json")
        if len(t) and (t.min() < 0 or t.max() >= len(v)):
            raise ValueError("triangle indices out of range")
    except (OSError, ValueError, KeyError, json.JSONDecodeError) as error:
        log.warning("scanned mesh cache entry %s is damaged (%s); rebuilding it", entry, error)
        shutil.rmtree(entry, ignore_errors=True)
        return None
    return ScanMesh(v, t, info, cached=True)


def store_mesh(root: Path, key: str, mesh: ScanMesh) -> None:
    """Write the entry beside its place, then rename it there; a failure only costs time."""
    try:
        root.mkdir(parents=True, exist_ok=True)
        tmp = Path(tempfile.mkdtemp(prefix=f".{key}.", dir=root))
        np.save(tmp / "vertices.npy", mesh.vertices, allow_pickle=False)
        np.save(tmp / "triangles.npy", mesh.triangles, allow_pickle=False)
        meta = {"format": FORMAT, "info": mesh.info, "build_seconds": mesh.build_seconds}
        (tmp / "meta.json").write_text(json.dumps(meta))
        try:
            tmp.rename(root / key)
        except OSError:  # another process stored it first
            shutil.rmtree(tmp, ignore_errors=True)
    except OSError as error:
        log.warning("scanned mesh cache %s not written (%s)", root, error)


def cached_mesh(points: np.ndarray, file_sha256: str, params: MeshParams) -> ScanMesh:
    """The mesh of ``points`` (from the file with that sha256) with ``params``, built once."""
    root = mesh_cache_dir()
    key = mesh_key(file_sha256, params)
    if root is not None:
        hit = load_mesh(root, key)
        if hit is not None:
            return hit
    mesh = build_mesh(points, params)
    if root is not None:
        store_mesh(root, key, mesh)
    return mesh
