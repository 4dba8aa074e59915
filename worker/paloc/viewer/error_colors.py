"""Colour the assembled map by its distance to the prior map (the paper's Fig. 6 view):
blue where the run's map lies on the prior map, red where it is ``clip`` metres or more off.
"""

from __future__ import annotations

import numpy as np

from paloc.viewer import palette


def distances_to(reference: np.ndarray, points: np.ndarray, clip: float) -> np.ndarray:
    """Nearest-neighbour distance of each point to ``reference``, capped at ``clip`` (m).

    The cap bounds the KD-tree search, which is what keeps this fast on large maps.
    """
    from scipy.spatial import cKDTree

    tree = cKDTree(reference, balanced_tree=False, compact_nodes=False)
    d, _ = tree.query(points, k=1, distance_upper_bound=clip, workers=-1)
    return np.minimum(d, clip)


def error_colors(reference: np.ndarray, points: np.ndarray, clip: float) -> np.ndarray:
    """(N, 3) uint8 colours of ``points`` by distance to ``reference`` (0 blue .. clip red)."""
    if clip <= 0:
        raise ValueError(f"clip must be positive, got {clip}")
    return palette.turbo(distances_to(reference, points, clip) / clip)
