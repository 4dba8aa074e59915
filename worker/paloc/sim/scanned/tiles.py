"""Cut a scanned mesh into square tiles, each one scene part.

One part of 5e5 triangles would do for ray casting, but the exact point-to-mesh distance
(``Raycaster.distance``, which the tests and the map noise use) measures a point against every
triangle of each part whose box holds it: tiles keep that to a few thousand.
"""

from __future__ import annotations

import numpy as np

from paloc.sim.scene_types import Part

TILE = 10.0  # m
SCAN_ALBEDO = 0.5  # the points carry no reflectance; a mid-grey surface


def tile_parts(vertices: np.ndarray, triangles: np.ndarray, tile: float = TILE) -> list[Part]:
    """Parts ``scan:i,j`` holding the triangles whose centroid falls in tile (i, j)."""
    centroid = vertices[triangles].mean(axis=1)
    cell = np.floor(centroid[:, :2] / tile).astype(np.int64)
    keys, inverse = np.unique(cell, axis=0, return_inverse=True)
    inverse = inverse.reshape(-1)
    order = np.argsort(inverse, kind="stable")
    bounds = np.searchsorted(inverse[order], np.arange(len(keys) + 1))
    parts = []
    for k, (i, j) in enumerate(keys):
        tri = triangles[order[bounds[k] : bounds[k + 1]]]
        used, local = np.unique(tri, return_inverse=True)
        parts.append(
            Part(f"scan:{i},{j}", vertices[used], local.reshape(tri.shape), albedo=SCAN_ALBEDO)
        )
    return parts
