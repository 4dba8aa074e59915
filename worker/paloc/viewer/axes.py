"""Coordinate axes (x red, y green, z blue) drawn as three lines of a screen width.

viser's frame is a mesh of some 1150 triangles, and software WebGL pays per triangle: one
frame cost 3-5 ms of a redraw there (docs/viewer.md), as much as a thousand map points.
Three line segments show the same axes for a tenth of that, and keep their width at any
distance.
"""

from __future__ import annotations

import numpy as np

from paloc.viewer import palette

BODY_AXES_PX = 6.0  # the pose being shown
MAP_AXES_PX = 3.0  # the map frame's origin


def add_axes(
    scene,
    name: str,
    length: float,
    px: float,
    position: tuple[float, float, float] | np.ndarray = (0.0, 0.0, 0.0),
    wxyz: tuple[float, float, float, float] | np.ndarray = (1.0, 0.0, 0.0, 0.0),
):
    """Add the axes node ``name`` (``length`` m, ``px`` screen pixels wide); returns its
    handle, whose ``position`` and ``wxyz`` move it."""
    ends = np.zeros((3, 2, 3), np.float32)
    ends[np.arange(3), 1, np.arange(3)] = length
    colours = np.repeat(palette.for_lines(np.array(palette.AXES))[:, None, :], 2, axis=1)
    return scene.add_line_segments(
        name,
        ends,
        colours,
        thickness=px,
        thickness_units="screen",
        position=tuple(float(v) for v in position),
        wxyz=tuple(float(v) for v in wxyz),
    )
