"""Rotations, quaternions and SE(3) poses: the one home of the geometry helpers.

Poses are 4x4 homogeneous matrices (world <- body), quaternions are xyzw (scipy and TUM
order), as everywhere in paloc.

The quaternion conversions a trajectory evaluation needs are plain numpy: ``paloc eval`` on
TUM/EuRoC files needs only rotation matrices of unit quaternions and the quaternion of one
alignment rotation. scipy's ``Rotation`` does both, but importing ``scipy.spatial`` costs
about 0.45 s of CPU, a quarter of the whole command on 10^5 poses; so this module imports
scipy (and gtsam, for the SE(3) exponential and logarithm) only inside the functions that
need it.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from numpy.typing import ArrayLike

from paloc.core.arrays import FloatArray


def matrices_from_quaternions(q: FloatArray) -> FloatArray:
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


def quaternion_from_matrix(R: ArrayLike) -> FloatArray:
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


def left_product_matrix(q: FloatArray) -> FloatArray:
    """(4, 4) matrix L with L @ p = q ⊗ p for quaternions xyzw: one matmul rotates N poses."""
    x, y, z, w = q
    return np.array([[w, -z, y, x], [z, w, -x, y], [-y, x, w, z], [-x, -y, -z, w]])


def pose_matrix(R: ArrayLike, t: ArrayLike) -> FloatArray:
    """The 4x4 pose of rotation ``R`` (3x3) and translation ``t`` (3,)."""
    T = np.eye(4)
    T[:3, :3] = R
    T[:3, 3] = t
    return T


def pose_from_quaternion(q_xyzw: FloatArray | Sequence[float], t: ArrayLike) -> FloatArray:
    """The 4x4 pose of a unit quaternion xyzw and a translation (scipy's conversion)."""
    from scipy.spatial.transform import Rotation

    return pose_matrix(Rotation.from_quat(q_xyzw).as_matrix(), t)


def skew(v: FloatArray) -> FloatArray:
    """The 3x3 matrix [v]x with [v]x w = v x w."""
    return np.array([[0.0, -v[2], v[1]], [v[2], 0.0, -v[0]], [-v[1], v[0], 0.0]])


def rodrigues(rotvecs: ArrayLike) -> FloatArray:
    """(N, 3) rotation vectors -> (N, 3, 3) matrices, vectorised (exact, small-angle safe)."""
    rv = np.atleast_2d(np.asarray(rotvecs, dtype=np.float64))
    theta: FloatArray = np.linalg.norm(rv, axis=1)  # numpy types norm(..., axis) as Any
    small = theta < 1e-8
    safe = np.where(small, 1.0, theta)
    a = np.where(small, 1.0 - theta**2 / 6, np.sin(theta) / safe)
    b = np.where(small, 0.5 - theta**2 / 24, (1 - np.cos(theta)) / safe**2)
    K = np.zeros((len(rv), 3, 3))
    K[:, 0, 1], K[:, 0, 2], K[:, 1, 2] = -rv[:, 2], rv[:, 1], -rv[:, 0]
    K[:, 1, 0], K[:, 2, 0], K[:, 2, 1] = rv[:, 2], -rv[:, 1], rv[:, 0]
    return np.eye(3) + a[:, None, None] * K + b[:, None, None] * (K @ K)


def so3_log(R: FloatArray) -> FloatArray:
    """The rotation vector of ``R`` (scipy's)."""
    from scipy.spatial.transform import Rotation

    return Rotation.from_matrix(R).as_rotvec()


def se3_log(T: ArrayLike) -> FloatArray:
    """The tangent vector (rotation, translation) of a 4x4 pose, in gtsam's convention."""
    import gtsam

    return gtsam.Pose3.Logmap(gtsam.Pose3(T))


def se3_exp(xi: ArrayLike) -> FloatArray:
    """The 4x4 pose of a tangent vector (rotation, translation), in gtsam's convention."""
    import gtsam

    return gtsam.Pose3.Expmap(xi).matrix()


def euler_to_matrix(ang: FloatArray) -> FloatArray:
    """(N, 3) yaw, pitch, roll -> (N, 3, 3) Rz(yaw) Ry(pitch) Rx(roll)."""
    y, p, r = ang[..., 0], ang[..., 1], ang[..., 2]
    cy, sy, cp, sp, cr, sr = np.cos(y), np.sin(y), np.cos(p), np.sin(p), np.cos(r), np.sin(r)
    R = np.empty(ang.shape[:-1] + (3, 3))
    R[..., 0, 0] = cy * cp
    R[..., 0, 1] = cy * sp * sr - sy * cr
    R[..., 0, 2] = cy * sp * cr + sy * sr
    R[..., 1, 0] = sy * cp
    R[..., 1, 1] = sy * sp * sr + cy * cr
    R[..., 1, 2] = sy * sp * cr - cy * sr
    R[..., 2, 0] = -sp
    R[..., 2, 1] = cp * sr
    R[..., 2, 2] = cp * cr
    return R


def matrix_to_quat(R: FloatArray) -> FloatArray:
    """(N, 3, 3) -> (N, 4) x, y, z, w with w >= 0 for the first and sign continuity after."""
    from scipy.spatial.transform import Rotation

    q = Rotation.from_matrix(R.reshape(-1, 3, 3)).as_quat()
    if len(q) > 1:
        flip = np.sign(np.einsum("ij,ij->i", q[1:], q[:-1]))
        flip[flip == 0] = 1
        sign = np.concatenate([[1.0 if q[0, 3] >= 0 else -1.0], flip])
        q = q * np.cumprod(sign)[:, None]
    elif q[0, 3] < 0:
        q = -q
    return q
