"""PCD and PLY maps: the header checked (``pcd_ply_header``), then read by open3d.

Double fields stay double: open3d's tensor reader keeps a PCD/PLY field's type, so survey
coordinates stored as float64 lose nothing.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from paloc.errors import InputFileError
from paloc.io.library_errors import first_line
from paloc.io.pcd_ply_header import check_complete, pcd_header, ply_header


def read_pcd_ply(path: Path, fmt: str) -> tuple[np.ndarray, str, str]:
    """(points float64, format label, how the file stores coordinates) of a ``pcd`` or
    ``ply`` file."""
    what = fmt.upper()
    layout = pcd_header(path) if fmt == "pcd" else ply_header(path)
    if layout.count == 0:
        raise InputFileError(path, f"map has no points ({what} header declares 0)")
    check_complete(path, layout, what)
    points, storage = _read_open3d(path)
    if len(points) == 0:
        raise InputFileError(
            path, f"corrupt {what}: header declares {layout.count} points, none read"
        )
    label = f"pcd-{layout.kind}" if fmt == "pcd" else "ply"
    return points, label, storage


def _read_open3d(path: Path) -> tuple[np.ndarray, str]:
    """Positions via open3d's tensor reader (the legacy one returns zeros for some binary
    PCDs with mixed field sizes; the tensor one keeps double fields double), and their type."""
    import open3d as o3d

    try:
        with o3d.utility.VerbosityContextManager(o3d.utility.VerbosityLevel.Error):
            cloud = o3d.t.io.read_point_cloud(str(path))
    except (UnicodeDecodeError, RuntimeError, ValueError) as err:  # a corrupt header's bytes
        kind = path.suffix[1:].upper()
        raise InputFileError(path, f"corrupt {kind}: {first_line(err)}") from None
    if "positions" not in cloud.point:
        return np.zeros((0, 3)), "float64"
    positions = cloud.point.positions.numpy()
    return positions.astype(np.float64, copy=False), str(positions.dtype)
