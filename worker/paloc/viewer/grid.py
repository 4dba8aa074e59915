"""The ground grid of a scene: 10 m sections as lines, cells as dots where they cross.

Software WebGL (the only WebGL of a machine without a GPU) pays for a screen-pixel line per
pixel it covers, and a 1 m grid under a 50 x 40 m site is some ninety lines across the whole
view: about a fifth of a redraw (docs/viewer.md, "Where the frame time goes"). The cells'
crossings as one point cloud show the same scale for less; the sections stay lines, lighter,
so the grid still reads as a grid. A point costs the same few microseconds per redraw
whatever its size, so the cells are 1 m only where that keeps to ``MAX_DOTS`` dots, and
2 m or 5 m on larger sites (none beyond).
"""

from __future__ import annotations

import numpy as np

from paloc.viewer import palette
from paloc.viewer.scene_geometry import grid_dots, grid_segments

DOT_SIZE = 0.04  # m: smaller than the map's points, which are the subject
MAX_DOTS = 600
CELLS = (1.0, 2.0, 5.0)  # m, divisors of the 10 m sections


def cell_dots(centre: np.ndarray, size: np.ndarray, z: float) -> tuple[float | None, np.ndarray]:
    """The finest of ``CELLS`` whose crossings under a ``size`` grid at height ``z`` are at
    most ``MAX_DOTS``, and those crossings; (None, no dots) if even the coarsest has more."""
    for cell in CELLS:
        dots = grid_dots(centre, size, z, cell)
        if len(dots) <= MAX_DOTS:
            return (cell if len(dots) else None), dots
    return None, np.zeros((0, 3), np.float32)


def cell_size(centre: np.ndarray, size: np.ndarray) -> float | None:
    """The cell size ``cell_dots`` picks (m; None: no dots)."""
    return cell_dots(centre, size, 0.0)[0]


def add_grid(scene, centre: np.ndarray, size: np.ndarray, z: float) -> tuple[list, float | None]:
    """Add ``/grid`` (section lines) and ``/grid_cells`` (cell crossings) to a viser scene;
    returns their handles and the cell size (m; None: sections only)."""
    _, sections = grid_segments(centre, size, z)
    handles = [
        scene.add_line_segments(
            "/grid",
            sections,
            palette.for_lines(palette.GRID_SECTION),
            thickness=1.0,
            thickness_units="screen",
        )
    ]
    cell, dots = cell_dots(centre, size, z)
    if len(dots):
        handles.append(
            scene.add_point_cloud(
                "/grid_cells",
                dots,
                palette.GRID_DOT,
                point_size=DOT_SIZE,
                precision="float32",
                point_shading="flat",
            )
        )
    return handles, cell
