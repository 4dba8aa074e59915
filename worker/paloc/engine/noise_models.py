"""The noise models the graph's factors carry: diagonal, robust, and a front-end step's."""

from __future__ import annotations

import gtsam
import numpy as np

from paloc.core.arrays import FloatArray
from paloc.engine.config import EngineConfig


def diagonal(rot: float, trans: float) -> gtsam.noiseModel.Diagonal:
    """Sigmas of a pose (gtsam order: rotation, then translation)."""
    return gtsam.noiseModel.Diagonal.Sigmas(np.array([rot] * 3 + [trans] * 3))


def odometry_covariance(cfg: EngineConfig, extra_cov: FloatArray | None) -> FloatArray:
    """6x6 covariance (gtsam order) of one front-end step: nominal plus the conditioning extra."""
    oc = cfg.odometry
    cov = np.diag(np.array([oc.sigma_rot] * 3 + [oc.sigma_trans] * 3) ** 2)
    return cov + extra_cov if extra_cov is not None else cov


def robust(cfg_name: str, k: float, base: gtsam.noiseModel.Base) -> gtsam.noiseModel.Base:
    """``base`` under a Huber or Cauchy kernel of width ``k`` (else ``base`` itself)."""
    if cfg_name == "huber":
        return gtsam.noiseModel.Robust.Create(gtsam.noiseModel.mEstimator.Huber.Create(k), base)
    if cfg_name == "cauchy":
        return gtsam.noiseModel.Robust.Create(gtsam.noiseModel.mEstimator.Cauchy.Create(k), base)
    return base
