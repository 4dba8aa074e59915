"""The one parser of a pose a user gives: the initial body pose of a run.

Two spellings reach it, with the conventions their users know:

- the command line (``paloc run``, ``paloc submit``): ``--initial-pose "x y z roll pitch
  yaw"`` (m, rad) or ``--initial-pose-file`` with a 4x4 (or 3x4) matrix; ``parse_initial_pose``;
- the API and the job a worker computes: 7 numbers ``x y z qx qy qz qw`` or 16 (a row-major
  4x4), as JSON; ``initial_pose_matrix``. ``paloc submit`` sends the CLI's pose as 16 numbers.

Both return a 4x4 body pose in the map frame, or None when no pose is given, and refuse a pose
that can never be right with a message naming the option.
"""

from __future__ import annotations

import numpy as np

from paloc.core.arrays import FloatArray
from paloc.core.geometry import pose_from_quaternion, pose_matrix
from paloc.errors import ConfigError, InputFileError

QUATERNION_NORM_TOLERANCE = 1e-2  # printed quaternions are rounded; a zero one is refused
ROTATION_TOLERANCE = 1e-3  # |R R^T - I| of a rotation printed to a few decimals


def _orthonormal(R: FloatArray) -> bool:
    return np.allclose(R @ R.T, np.eye(3), atol=ROTATION_TOLERANCE)


def parse_initial_pose(text: str | None = None, path: str | None = None) -> FloatArray | None:
    """'x y z roll pitch yaw' (m, rad) or a 4x4 text file -> 4x4 body pose in the map."""
    if text is not None and path is not None:
        raise ConfigError("--initial-pose", "give either --initial-pose or --initial-pose-file")
    if text is not None:
        try:
            vals = [float(v) for v in text.replace(",", " ").split()]
        except ValueError as error:
            raise ConfigError("--initial-pose", f"not numbers: {text!r}") from error
        if len(vals) != 6:
            raise ConfigError(
                "--initial-pose", f"need 6 numbers 'x y z roll pitch yaw', got {len(vals)}"
            )
        if not np.all(np.isfinite(vals)):
            raise ConfigError("--initial-pose", f"every number must be finite: {text!r}")
        from scipy.spatial.transform import Rotation

        return pose_matrix(Rotation.from_euler("ZYX", vals[5:2:-1]).as_matrix(), vals[:3])
    if path is not None:
        try:
            T = np.loadtxt(path, dtype=float).reshape(-1)
        except (OSError, ValueError) as error:
            raise InputFileError(path, f"cannot read a 4x4 matrix ({error})") from error
        if T.size not in (12, 16):
            raise InputFileError(path, f"expected a 4x4 (or 3x4) matrix, got {T.size} numbers")
        M = np.eye(4)
        M[: T.size // 4] = T.reshape(-1, 4)
        if not _orthonormal(M[:3, :3]):
            raise InputFileError(path, "the rotation part is not orthonormal")
        if np.linalg.det(M[:3, :3]) < 0 or not np.allclose(M[3], [0, 0, 0, 1]):
            raise InputFileError(path, "not a rigid transform (reflected, or last row not 0 0 0 1)")
        return M
    return None


def initial_pose_matrix(values: list[float] | None) -> FloatArray | None:
    """7 numbers (x y z qx qy qz qw) or 16 (row-major 4x4) to a 4x4 body pose.

    A pose that can never be right (non-finite, zero or non-unit quaternion, a 4x4 whose
    rotation is not a rotation or whose last row is not 0 0 0 1) is a ``ConfigError`` here,
    so the API refuses it before queueing and a worker never computes it.
    """
    if values is None:
        return None
    numbers = np.asarray(values, dtype=float)
    if numbers.size not in (7, 16):
        raise ConfigError("initial_pose", "needs 7 (x y z qx qy qz qw) or 16 numbers")
    if not np.all(np.isfinite(numbers)):
        raise ConfigError("initial_pose", "every number must be finite")
    if numbers.size == 16:
        pose = numbers.reshape(4, 4)
        rotation = pose[:3, :3]
        if not np.allclose(pose[3], [0, 0, 0, 1], atol=1e-9):
            raise ConfigError("initial_pose", "the last row of a 4x4 pose must be 0 0 0 1")
        if not (_orthonormal(rotation) and np.linalg.det(rotation) > 0):
            raise ConfigError(
                "initial_pose",
                "the 3x3 rotation of the 4x4 pose is not a rotation (orthonormal, determinant +1)",
            )
        return pose.copy()
    norm = float(np.linalg.norm(numbers[3:7]))
    if abs(norm - 1.0) > QUATERNION_NORM_TOLERANCE:
        raise ConfigError(
            "initial_pose", f"qx qy qz qw must be a unit quaternion (its norm is {norm:.4g})"
        )
    return pose_from_quaternion(numbers[3:7] / norm, numbers[:3])
