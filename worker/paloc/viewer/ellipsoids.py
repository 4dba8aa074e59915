"""Degeneracy ellipsoids (the paper's Fig. 5): one per sampled pose, semi-axes along the body
x/y/z axes proportional to the constraint ratios s_x, s_y, s_z, so a flat ellipsoid shows the
direction the prior map did not constrain. The overall size carries no meaning.

The ratios are per *body* axis (each correspondence counts for the body axis its map normal is
closest to), so the ellipsoid is rotated with the body pose.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from paloc.viewer import palette
from paloc.viewer.run_outputs import RunOutputs


@dataclass
class Ellipsoids:
    index: np.ndarray  # (K,) pose indices
    positions: np.ndarray  # (K, 3)
    wxyzs: np.ndarray  # (K, 4)
    scales: np.ndarray  # (K, 3) semi-axes in metres
    colors: np.ndarray  # (K, 3) uint8

    def __len__(self) -> int:
        return len(self.index)


def evenly(candidates: np.ndarray, max_count: int) -> np.ndarray:
    """At most ``max_count`` entries of ``candidates`` spread evenly, first and last kept."""
    if len(candidates) <= max_count:
        return candidates
    picks = np.linspace(0, len(candidates) - 1, max_count).round().astype(int)
    return candidates[np.unique(picks)]


def degeneracy_ellipsoids(
    run: RunOutputs, radius: float, max_count: int = 150, floor: float = 0.08
) -> Ellipsoids:
    """Ellipsoids at up to ``max_count`` poses that have a degeneracy analysis.

    ``floor`` keeps a fully unconstrained axis (s = 0) visible as a thin disc.
    """
    ratios = run.diagnostics.ratios
    has = np.flatnonzero(np.isfinite(ratios).all(axis=1))
    idx = evenly(has, max_count)
    flagged = np.array([bool(f) for f in run.diagnostics.flagged[idx]], dtype=bool)
    colors = np.where(flagged[:, None], palette.ELLIPSOID_DEGENERATE, palette.ELLIPSOID_OK).astype(
        np.uint8
    )
    return Ellipsoids(
        index=idx,
        positions=run.trajectory.positions[idx],
        wxyzs=run.trajectory.quaternions_wxyz[idx],
        scales=radius * np.clip(ratios[idx], floor, 1.0),
        colors=colors.reshape(-1, 3),
    )


def icosphere(subdivisions: int = 2) -> tuple[np.ndarray, np.ndarray]:
    """Unit sphere (vertices float32, faces uint32) to instance for every ellipsoid."""
    import trimesh

    sphere = trimesh.creation.icosphere(subdivisions=subdivisions)
    return sphere.vertices.astype(np.float32), sphere.faces.astype(np.uint32)
