"""The two quaternion conversions a trajectory evaluation needs, in plain numpy.

``paloc eval`` on TUM/EuRoC files needs only rotation matrices of unit quaternions and the
quaternion of one alignment rotation. scipy's ``Rotation`` does both, but importing
``scipy.spatial`` costs about 0.45 s of CPU, a quarter of the whole command on 10^5 poses;
everything else that needs rotations (slerp, KITTI matrices, the engine) still uses scipy,
imported where it is used. Quaternions are xyzw, as everywhere in paloc.
"""

from __future__ import annotations

import numpy as np


def matrices_from_quaternions(q: np.ndarray) -> np.ndarray:
    """(N, 3, 3) rotation matrices of unit quaternions (N, 4) xyzw."""
    x, y, z, w = q.T
    xx, yy, zz = x * x, y * y, z * z
    xy, xz, yz, wx, wy, wz = x * y, x * z, y * z, w * x, w * y, w * z
    R = np.empty((len(q), 3, 3))
    R[:, 0, 0] = 1 - 2 * (yy + zz)
    R[:, 0, 1] = 2 * (xy - wz)
    R[:, 0, 2] = 2 * (xz + wy)
    R[:, 1, 0] = 2 * (xy + wz)
    R[:, 1, 1] = 1 - 2 * (xx + zz)
    R[:, 1, 2] = 2 * (yz - wx)
    R[:, 2, 0] = 2 * (xz - wy)
    R[:, 2, 1] = 2 * (yz + wx)
    R[:, 2, 2] = 1 - 2 * (xx + yy)
    return R


def quaternion_from_matrix(R: np.ndarray) -> np.ndarray:
    """Unit quaternion xyzw of one rotation matrix, w >= 0.

    Bar-Itzhack's method: the eigenvector of the largest eigenvalue of a symmetric 4x4 matrix
    built from R; exact for a rotation and the nearest rotation's quaternion otherwise.
    """
    (a, b, c), (d, e, f), (g, h, i) = np.asarray(R, dtype=np.float64)
    K = (
        np.array(
            [
                [a - e - i, d + b, g + c, h - f],
                [d + b, e - a - i, h + f, c - g],
                [g + c, h + f, i - a - e, d - b],
                [h - f, c - g, d - b, a + e + i],
            ]
        )
        / 3.0
    )
    q = np.linalg.eigh(K)[1][:, -1]
    return q if q[3] >= 0 else -q


def left_product_matrix(q: np.ndarray) -> np.ndarray:
    """(4, 4) matrix L with L @ p = q ⊗ p for quaternions xyzw: one matmul rotates N poses."""
    x, y, z, w = q
    return np.array([[w, -z, y, x], [z, w, -x, y], [-y, x, w, z], [-x, -y, -z, w]])
