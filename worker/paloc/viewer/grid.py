"""The ground grid of a scene: 10 m sections as lines, 1 m cells as dots where they cross.

Software WebGL (the only WebGL of a machine without a GPU) pays for a screen-pixel line per
pixel it covers, and a 1 m grid under a 50 x 40 m site is some ninety lines across the whole
view: about a fifth of a redraw (docs/viewer.md, "Where the frame time goes"). The cells'
crossings as one point cloud show the same scale for a few milliseconds; the sections stay
lines, lighter, so the grid still reads as a grid.
"""

from __future__ import annotations

import numpy as np

from paloc.viewer import palette
from paloc.viewer.scene_geometry import grid_dots, grid_segments

DOT_SIZE = 0.04  # m: smaller than the map's points, which are the subject


def add_grid(scene, centre: np.ndarray, size: np.ndarray, z: float) -> list:
    """Add ``/grid`` (section lines) and ``/grid_cells`` (cell crossings) to a viser scene;
    returns their handles."""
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
    dots = grid_dots(centre, size, z)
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
    return handles
