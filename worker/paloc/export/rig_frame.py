"""Poses of another sensor of the rig: the run's poses are of the IMU (the body frame); a camera
or the LiDAR is reached through a rigid extrinsic T_imu_sensor (sensor coordinates into the
IMU frame), given as 16 numbers (a row-major 4x4) or 7 (``x y z qx qy qz qw``), the run's own
LiDAR extrinsic, or a frame of the bag's /tf_static.

Covariances are on the right (body-frame) tangent space in gtsam's order [rot, trans]; moving
the body by E turns a perturbation xi into Ad(E^-1) xi.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from paloc.core.geometry import pose_from_quaternion, skew
from paloc.errors import ConfigError


def parse_extrinsic(text: str) -> np.ndarray:
    """16 or 7 numbers (spaces or commas) -> a checked rigid 4x4."""
    try:
        values = [float(v) for v in text.replace(",", " ").split()]
    except ValueError:
        raise ConfigError("extrinsic", f"{text!r} is not a list of numbers") from None
    if len(values) == 16:
        T = np.asarray(values).reshape(4, 4)
    elif len(values) == 7:
        q = np.asarray(values[3:])
        if not np.isfinite(q).all() or np.linalg.norm(q) < 1e-9:
            raise ConfigError("extrinsic", "the quaternion qx qy qz qw is zero or not finite")
        T = pose_from_quaternion(q / np.linalg.norm(q), np.asarray(values[:3]))
    else:
        raise ConfigError(
            "extrinsic", f"{len(values)} numbers; give 16 (a 4x4) or 7 (x y z qx qy qz qw)"
        )
    return checked_rigid(T, "extrinsic")


def checked_rigid(T: np.ndarray, field: str) -> np.ndarray:
    T = np.asarray(T, dtype=np.float64)
    if T.shape != (4, 4) or not np.isfinite(T).all():
        raise ConfigError(field, "must be a finite 4x4 matrix")
    R = T[:3, :3]
    if np.abs(R @ R.T - np.eye(3)).max() > 1e-6 or np.linalg.det(R) < 0:
        raise ConfigError(field, "the rotation part is not a rotation (orthonormal, det +1)")
    if np.abs(T[3] - [0, 0, 0, 1]).max() > 1e-12:
        raise ConfigError(field, "the last row must be 0 0 0 1")
    return T


def sensor_extrinsic(
    frame: str, extrinsic: str | None, T_imu_lidar: np.ndarray | None, bag: Path | None
) -> np.ndarray:
    """T_imu_sensor for ``frame`` (imu, lidar or a /tf_static frame) or ``extrinsic``."""
    if extrinsic is not None:
        return parse_extrinsic(extrinsic)
    if frame == "imu":
        return np.eye(4)
    if frame == "lidar":
        if T_imu_lidar is None:
            raise ConfigError("frame", "the run records no T_imu_lidar; pass --extrinsic")
        return checked_rigid(T_imu_lidar, "T_imu_lidar")
    return _static_frame(frame, bag)


def _static_frame(frame: str, bag: Path | None) -> np.ndarray:
    from paloc.io.bag_reader import SequenceReader

    if bag is None or not bag.exists():
        raise ConfigError("frame", f"{frame!r}: the run's bag is not here to read /tf_static")
    with SequenceReader(bag, require_lidar=False) as reader:
        imu_frame = reader.frame_of(reader.imu_topic)
        tree = reader.static_tree()
    if imu_frame is None:
        raise ConfigError("frame", f"{frame!r}: the bag's IMU messages name no frame")
    found = tree.lookup(imu_frame, frame)
    if found is None:
        frames = ", ".join(sorted(tree.frames)) or "none"
        raise ConfigError(
            "frame", f"{frame!r} is not linked to {imu_frame!r} in /tf_static (frames: {frames})"
        )
    return checked_rigid(found.T, f"/tf_static {imu_frame} <- {frame}")


def adjoint(T: np.ndarray) -> np.ndarray:
    """6x6 adjoint of a pose in [rot, trans] order."""
    R, t = T[:3, :3], T[:3, 3]
    Ad = np.zeros((6, 6))
    Ad[:3, :3] = R
    Ad[3:, 3:] = R
    Ad[3:, :3] = skew(t) @ R
    return Ad


def moved_covariance(covariance: np.ndarray, T_imu_sensor: np.ndarray) -> np.ndarray:
    """(M, 6, 6) body-frame covariances of the IMU -> of the sensor."""
    A = adjoint(np.linalg.inv(T_imu_sensor))
    return A @ covariance @ A.T
