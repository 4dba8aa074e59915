"""LAS and LAZ maps, read by laspy after their header is checked (``las_header``).

Coordinates are the stored integers times the header's scale plus its offset, in float64; the
scale is the map's coordinate step everywhere.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from paloc.errors import InputFileError
from paloc.io.las_header import check_las_header
from paloc.io.library_errors import first_line


def read_las(path: Path) -> tuple[np.ndarray, str, float]:
    """(points float64, how the file stores coordinates, the largest axis scale)."""
    import laspy
    import lazrs

    check_las_header(path)  # before laspy, which trusts every count of the header
    try:
        las = laspy.read(path)
    except (laspy.errors.LaspyException, lazrs.LazrsError, ValueError, OSError, EOFError) as err:
        raise InputFileError(
            path, f"truncated or corrupt LAS/LAZ file: {first_line(err)}"
        ) from None
    scales, offsets = las.header.scales, las.header.offsets
    storage = (
        f"int32 x scale {'/'.join(f'{v:g}' for v in scales)} m + offset "
        f"{'/'.join(f'{v:g}' for v in offsets)} m"
    )
    # x/y/z are the integers times scale plus offset, in float64
    xyz = np.column_stack([np.asarray(las.x), np.asarray(las.y), np.asarray(las.z)])
    return xyz, storage, float(max(scales))
