"""The honest sigma: a pose's covariance widened by how far its final pose lies from its
trusted registration, along the directions the registration measures only."""

import numpy as np

from paloc.engine.quality import FrameTrust
from paloc.engine.smoothing import Smoothed
from paloc.engine.uncertainty import widened


def _frame(registered=None, observed=None) -> FrameTrust:
    return FrameTrust(0.0, registered is not None, "tracking", "", "", np.zeros((0, 3)), 1.0,
                      registered=registered, observed=observed)  # fmt: skip


def test_disagreement_widens_every_axis_of_its_block():
    final = np.eye(4)
    registered = np.eye(4)
    registered[:3, 3] = [0.03, 0.0, 0.0]  # 3 cm along x
    all_dirs = np.eye(6)
    only_yz = np.eye(6)[:, [0, 1, 2, 4, 5]]  # translation along x not measured
    cov0 = np.tile(np.eye(6) * 1e-6, (3, 1, 1))
    smoothed = Smoothed(np.tile(final, (3, 1, 1)), cov0, {}, 0.0)
    frames = [_frame(registered, all_dirs), _frame(registered, only_yz), _frame()]
    out = widened(smoothed, frames, char_length=3.0).covariances
    assert np.allclose(np.diag(out[0])[3:], 1e-6 + 0.03**2)  # every translation axis
    assert np.allclose(np.diag(out[0])[:3], 1e-6)  # no rotation offset
    assert np.allclose(out[1], cov0[1])  # the offset lies along an unmeasured direction
    assert np.allclose(out[2], cov0[2])  # no registration: the marginal as it was
    assert np.allclose(smoothed.covariances, cov0)  # the input is not changed
