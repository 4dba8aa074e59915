"""A reference/estimate pair with everything association must cope with, and the statistics
compared with evo."""

from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation

from paloc.core.trajectory import Trajectory

STATS = ("rmse", "mean", "median", "std", "min", "max", "sse")


def make_pair(seed: int, n: int = 400) -> tuple[Trajectory, Trajectory]:
    """A wobbly helix reference and a noisy, drifting, rigidly offset estimate with jittered
    stamps at a different rate (so association drops and re-pairs poses)."""
    rng = np.random.default_rng(seed)
    t = 100.0 + np.arange(n) * 0.1
    a = t * 0.3
    pos = np.column_stack([10 * np.cos(a), 10 * np.sin(a), 0.5 * t + 0.2 * np.sin(3 * a)])
    rot = Rotation.from_euler("zyx", np.column_stack([a, 0.1 * np.sin(a), 0.05 * np.cos(2 * a)]))
    ref = Trajectory.from_rotations(t, pos, rot)
    m = int(n * 0.9)
    te = 100.0 + np.sort(rng.uniform(0, n * 0.1, m))
    te = np.unique(np.round(te, 6))
    pe = np.column_stack([np.interp(te, t, pos[:, k]) for k in range(3)])
    pe += rng.normal(0, 0.05, pe.shape) + np.outer(te - te[0], [0.002, -0.001, 0.0005])
    re = Rotation.from_rotvec(rng.normal(0, 0.01, (len(te), 3))) * Rotation.from_euler(
        "z", np.interp(te, t, a)[:, None]
    )
    off = Rotation.from_euler("zyx", [0.7, 0.1, -0.2])
    pe = 1.3 * pe @ off.as_matrix().T + [5.0, -3.0, 1.0]
    est = Trajectory.from_rotations(te, pe, off * re)
    return ref, est
