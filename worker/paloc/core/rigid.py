"""Is a typed-in 4x4 matrix a rigid transform? The one check every extrinsic goes through."""

from __future__ import annotations

import numpy as np

RIGID_TOLERANCE = 1e-6  # |R R^T - I| and |det R - 1| of an extrinsic


def rigid_problem(matrix: object, tolerance: float = RIGID_TOLERANCE) -> str | None:
    """Why ``matrix`` is not a 4x4 rigid transform (rotation and translation), or None.

    An extrinsic is typed into a config, not printed by a program: a scale, a shear, a
    reflection or a missing last row is a mistake, and a scaled one (mm for m) makes every
    scan 1000 times its size, which the front end takes minutes to fail on."""
    try:
        T = np.asarray(matrix, dtype=float)
    except (TypeError, ValueError):
        return "must be a 4x4 matrix of numbers"
    if T.shape != (4, 4):
        return f"must be 4x4 (row-major), got shape {T.shape}"
    if not np.all(np.isfinite(T)):
        return "every number must be finite"
    if not np.any(T):
        return "is all zero (not a transform; leave it out for the bag's own extrinsic)"
    if not np.allclose(T[3], [0, 0, 0, 1], rtol=0, atol=tolerance):
        return "the last row must be 0 0 0 1"
    R = T[:3, :3]
    error = float(np.abs(R @ R.T - np.eye(3)).max())
    if error > tolerance:
        return (
            f"the 3x3 rotation is not orthonormal (|R R^T - I| = {error:.3g} > "
            f"{tolerance:g}; a scale or a shear is not an extrinsic)"
        )
    if abs(float(np.linalg.det(R)) - 1.0) > tolerance:
        return "the 3x3 rotation has determinant -1 (a reflection, not a rotation)"
    return None
