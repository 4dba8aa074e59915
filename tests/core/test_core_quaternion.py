"""The numpy quaternion conversions used by ``paloc eval`` agree with scipy's Rotation."""

from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation

from paloc.core.geometry import (
    left_product_matrix,
    matrices_from_quaternions,
    quaternion_from_matrix,
)
from paloc.eval.pose_error import rotation_angle


def rotations() -> Rotation:
    """Random rotations plus the hard cases: identity, tiny angles, and angles near pi."""
    axes = Rotation.random(6, random_state=1).apply(np.eye(3)[[0, 1, 2, 0, 1, 2]])
    angles = np.array([0.0, 1e-9, 1e-5, np.pi - 1e-7, np.pi, np.pi - 1e-3])
    special = Rotation.from_rotvec(axes * angles[:, None])
    return Rotation.concatenate([Rotation.random(500, random_state=0), special])


def test_matrices_and_angles_match_scipy() -> None:
    rot = rotations()
    R = matrices_from_quaternions(rot.as_quat())
    np.testing.assert_allclose(R, rot.as_matrix(), atol=1e-15)
    np.testing.assert_allclose(rotation_angle(R), rot.magnitude(), rtol=1e-12, atol=1e-15)


def test_quaternion_of_a_matrix_and_left_product_match_scipy() -> None:
    rot = rotations()
    for k in range(len(rot)):
        q = quaternion_from_matrix(rot[k].as_matrix())
        ref = rot[k].as_quat()
        np.testing.assert_allclose(q * np.sign(q @ ref), ref, atol=1e-12)
    a, b = Rotation.random(random_state=3), Rotation.random(40, random_state=4)
    product = b.as_quat() @ left_product_matrix(a.as_quat()).T
    np.testing.assert_allclose(matrices_from_quaternions(product), (a * b).as_matrix(), atol=1e-14)
