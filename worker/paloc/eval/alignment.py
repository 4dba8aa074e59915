"""Alignment of an estimate onto the reference: none, SE(3)/Sim(3) Umeyama, origin.

The default is ``none``: a ground-truth service produces poses in the prior-map frame, so any
alignment hides a real frame error. The chosen method, the transform actually applied and the
number of poses it used are returned so the report can state them (the most common source of
"my numbers differ from evo" reports is an unstated alignment).

Umeyama (1991): with centred point sets, the cross-covariance Σ = (1/n) Σ_i y_i x_iᵀ, its SVD
U D Vᵀ, and S = diag(1, 1, sign(det U det V)), the rotation is R = U S Vᵀ, the scale
c = tr(D S) / σ_x² (σ_x² the mean squared norm of the centred x), and t = μ_y − c R μ_x.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from paloc.core.arrays import FloatArray
from paloc.core.geometry import pose_matrix
from paloc.core.trajectory import Trajectory
from paloc.errors import ConfigError, PalocError

METHODS = ("none", "se3", "sim3", "origin")


class AlignmentError(PalocError):
    """The alignment cannot be computed (too few or degenerate poses)."""


@dataclass
class Alignment:
    method: str
    rotation: FloatArray  # (3, 3)
    translation: FloatArray  # (3,)
    scale: float
    n_used: int  # matched poses the transform was estimated from (0 for none)

    @property
    def matrix(self) -> FloatArray:
        """4x4 similarity [sR t; 0 1] applied to the estimate."""
        return pose_matrix(self.scale * self.rotation, self.translation)

    def apply(self, traj: Trajectory) -> Trajectory:
        return traj.transformed(pose_matrix(self.rotation, self.translation), self.scale)

    def to_dict(self) -> dict[str, Any]:
        return {
            "method": self.method,
            "n_poses_used": self.n_used,
            "scale": self.scale,
            "matrix": self.matrix.tolist(),
        }


def umeyama(x: FloatArray, y: FloatArray, with_scale: bool) -> tuple[FloatArray, FloatArray, float]:
    """(R, t, c) minimising Σ‖y_i − (c R x_i + t)‖² for (n, 3) point sets."""
    n = x.shape[0]
    mu_x, mu_y = x.mean(axis=0), y.mean(axis=0)
    xc, yc = x - mu_x, y - mu_y
    sigma_x = float((xc * xc).sum()) / n
    cov = yc.T @ xc / n
    U, d, Vt = np.linalg.svd(cov)
    if np.count_nonzero(d > np.finfo(d.dtype).eps) < 2:
        raise AlignmentError(
            f"the {n} poses used for alignment are (nearly) collinear or "
            "identical: the rotation is undetermined"
        )
    S = np.eye(3)
    if np.linalg.det(U) * np.linalg.det(Vt) < 0:
        S[2, 2] = -1.0
    R = U @ S @ Vt
    c = float(np.trace(np.diag(d) @ S) / sigma_x) if with_scale else 1.0
    t = mu_y - c * R @ mu_x
    return R, t, c


def compute_alignment(
    ref: Trajectory, est: Trajectory, method: str = "none", n_align: int | None = None
) -> Alignment:
    """The transform that maps matched ``est`` onto matched ``ref``.

    ``n_align`` restricts SE(3)/Sim(3) to the first N matched poses (None or -1 = all).
    """
    if method not in METHODS:
        raise ConfigError("align", f"unknown method {method!r}; choose one of {METHODS}")
    if len(ref) != len(est):
        raise AlignmentError(f"alignment needs matched poses, got {len(ref)} vs {len(est)}")
    if method == "none":
        return Alignment("none", np.eye(3), np.zeros(3), 1.0, 0)
    if len(est) == 0:
        raise AlignmentError("no matched poses to align")
    if method == "origin":
        T = ref.matrices()[0] @ np.linalg.inv(est.matrices()[0])
        return Alignment("origin", T[:3, :3], T[:3, 3], 1.0, 1)
    n = len(est) if n_align in (None, -1) else int(n_align)
    if n < 3 or n > len(est):
        raise AlignmentError(
            f"{method} alignment needs at least 3 matched poses, got {min(n, len(est))}"
            f" ({len(est)} matched, n_align={n_align})"
        )
    R, t, c = umeyama(est.positions[:n], ref.positions[:n], with_scale=method == "sim3")
    return Alignment(method, R, t, c, n)
