"""Point-cloud files written by paloc: one home for every writer.

- ``write_pcd`` / ``write_ply``: binary PCD (``DATA binary``, float32 or float64 x y z) and
  binary little-endian PLY, written directly (the simulator's prior maps, the engine's output
  map; no open3d needed, whose import alone takes a second), and ``read_pcd_xyz``, the reader
  of exactly those PCD files;
- ``write_cloud``: any open3d-supported file (PCD, PLY, ... by extension), at the dtype of the
  points given (float64 keeps UTM-far coordinates exact), with optional colours.

Reading maps for a run is ``paloc.io.map_loader``'s job.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np


def write_pcd(path: str | Path, points: np.ndarray, dtype: type = np.float32) -> None:
    """Binary PCD of x y z in ``dtype`` (float32, or float64 for coordinates far from zero)."""
    pts = np.ascontiguousarray(points, dtype=np.dtype(dtype).newbyteorder("<"))
    n, size = len(pts), pts.dtype.itemsize
    header = (
        "# .PCD v0.7 - Point Cloud Data file format\n"
        f"VERSION 0.7\nFIELDS x y z\nSIZE {size} {size} {size}\nTYPE F F F\nCOUNT 1 1 1\n"
        f"WIDTH {n}\nHEIGHT 1\nVIEWPOINT 0 0 0 1 0 0 0\nPOINTS {n}\nDATA binary\n"
    )
    with open(path, "wb") as f:
        f.write(header.encode("ascii"))
        f.write(pts.tobytes())


def write_ply(path: str | Path, points: np.ndarray) -> None:
    pts = np.ascontiguousarray(points, dtype="<f4")
    header = (
        "ply\nformat binary_little_endian 1.0\ncomment paloc simulated TLS prior map\n"
        f"element vertex {len(pts)}\nproperty float x\nproperty float y\nproperty float z\n"
        "end_header\n"
    )
    with open(path, "wb") as f:
        f.write(header.encode("ascii"))
        f.write(pts.tobytes())


def read_pcd_xyz(path: str | Path) -> np.ndarray:
    """Reader for the files ``write_pcd`` writes (binary float32 or float64 x y z)."""
    data = Path(path).read_bytes()
    end = data.index(b"DATA binary\n") + len(b"DATA binary\n")
    dtype = "<f8" if b"\nSIZE 8 8 8\n" in data[:end] else "<f4"
    return np.frombuffer(data[end:], dtype=dtype).reshape(-1, 3).astype(np.float64)


def write_cloud(path: str | Path, points: np.ndarray, colours: np.ndarray | None = None) -> bool:
    """Write ``points`` (N, 3) with open3d in binary, colours (N, 3) floats in 0-1 if given;
    False when open3d could not write the file (the caller says what that means)."""
    import open3d as o3d

    cloud = o3d.t.geometry.PointCloud(o3d.core.Tensor(points))
    if colours is not None:
        cloud.point.colors = o3d.core.Tensor(colours)
    return o3d.t.io.write_point_cloud(str(path), cloud, write_ascii=False)
