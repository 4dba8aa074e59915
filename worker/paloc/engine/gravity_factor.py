"""Norm-constrained gravity factor (NG), the paper's §II-B, as a gtsam CustomFactor.

While still, the accelerometer measures only the reaction to gravity: a_m^b = -g. Rotated
into the world, a^w = R a_m^b must point opposite to the unit gravity state g, and g must stay
unit length:  e_dir = a^w/|a^w| + g  (3),  e_mag = |g| - 1  (1).  The factor ties the pose's
roll and pitch to a gravity direction shared by all stationary frames (yaw is unobservable
and gets zero Jacobian, as it should).

Jacobians (gtsam Pose3 tangent is [rot, trans], right perturbation R Exp(w)):
  d e_dir / d w = P(u) (-R [a]x) / |u|,  u = R a, P(u) = I - u u^T/|u|^2;  d e_dir / d t = 0
  d e_dir / d g = I;  d e_mag / d g = g^T / |g|;  d e_mag / d pose = 0
"""

from __future__ import annotations

from functools import partial

import gtsam
import numpy as np

from paloc.core.arrays import FloatArray
from paloc.core.geometry import skew


def gravity_error(
    acc_body: FloatArray, pose: gtsam.Pose3, g: FloatArray, want_jacobians: bool = False
) -> tuple[FloatArray, FloatArray | None, FloatArray | None]:
    """Residual (4,) and, on request, Jacobians w.r.t. pose (4x6) and gravity state (4x3)."""
    R = pose.rotation().matrix()
    u = R @ acc_body
    nu = float(np.linalg.norm(u))
    ng = float(np.linalg.norm(g))
    err = np.concatenate([u / nu + g, [ng - 1.0]])
    if not want_jacobians:
        return err, None, None
    P = (np.eye(3) - np.outer(u, u) / nu**2) / nu
    Hp = np.zeros((4, 6))
    Hp[:3, :3] = P @ (-R @ skew(acc_body))
    Hg = np.zeros((4, 3))
    Hg[:3] = np.eye(3)
    Hg[3] = g / ng
    return err, Hp, Hg


def _custom_error(
    acc_body: FloatArray,
    this: gtsam.CustomFactor,
    values: gtsam.Values,
    H: gtsam.JacobianVector | None,
) -> FloatArray:
    keys = this.keys()
    pose = values.atPose3(keys[0])
    g = values.atPoint3(keys[1])
    err, Hp, Hg = gravity_error(acc_body, pose, g, want_jacobians=H is not None)
    if H is not None:
        assert Hp is not None and Hg is not None  # asked for with want_jacobians
        H[0] = Hp
        H[1] = Hg
    return err


def make_gravity_factor(
    pose_key: int, gravity_key: int, acc_body: FloatArray, sigma: float
) -> gtsam.CustomFactor:
    """NG on (pose, g) from the mean specific force of a stationary frame (body frame)."""
    acc = np.asarray(acc_body, dtype=float).reshape(3)
    if not np.linalg.norm(acc) > 1e-6:
        raise ValueError("gravity factor needs a non-zero accelerometer reading")
    noise = gtsam.noiseModel.Isotropic.Sigma(4, sigma)
    return gtsam.CustomFactor(noise, [pose_key, gravity_key], partial(_custom_error, acc))
