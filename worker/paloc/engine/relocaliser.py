"""Relocalisation of a lost run: where in the map is this scan, if it can be said at all?

No registration has been trusted for a while, or the front end failed. The current scan is
searched for around the prediction (the initialisation's search restricted to the floor cells
within a radius that grows with the time lost), and over the whole map once the run counts as
lost; a pose is taken only under the initialisation's acceptance tests (fit, no distinct
runner-up, pulled back along every direction), so a place that fits as well as another is
never taken.

A local search first refines the prediction itself: where the bridge held (the common case:
the IMU carried the run through a few bad scans), that one refinement lands within the
tracking's gate of it and passes the same tests, in tens of milliseconds instead of the
hundreds a search of the envelope costs. It is taken as a trusted registration would be
(the tracking trusts one within its gate without a search); anything else goes to the search.
"""

from __future__ import annotations

import logging

import numpy as np

from paloc.core.arrays import FloatArray
from paloc.engine.initialization import InitialisationError, InitResult, initialise
from paloc.engine.inputs import Inputs
from paloc.engine.start_search import Region
from paloc.engine.trust import tangent

log = logging.getLogger(__name__)


class Relocaliser:
    """Searches the map for a frame the tracking lost (``kind``: "local" or "global")."""

    def __init__(self, inputs: Inputs):
        self.inputs = inputs

    def __call__(
        self, kind: str, points: FloatArray, T_pred: FloatArray, radius: float, yaw_tol: float
    ) -> InitResult | None:
        """The frame's pose, or None. "local": within ``radius`` (m) and ``yaw_tol`` (rad) of
        the prediction; "global": anywhere in the map, but still within ``yaw_tol`` of the
        predicted heading when there is an IMU (its gyro drifts by fractions of a degree per
        second, so a place turned against the bridge, the mirror of a symmetric hall, is
        not the run's), and clearly better than any other place (``init.confirm_margin``)."""
        cfg = self.inputs.cfg
        if kind == "local":
            held = self._bridge_held(points, T_pred)
            if held is not None:
                return held
        # gravity in the body frame from the tracked attitude: the search keeps roll and pitch
        acc = T_pred[:3, :3].T @ np.array([0.0, 0.0, cfg.imu.gravity])
        yaw = float(np.arctan2(T_pred[1, 0], T_pred[0, 0]))
        if kind == "local":
            region = Region(T_pred[:3, 3], radius, yaw, yaw_tol)
        else:
            heading = yaw_tol if self.inputs.use_imu else np.pi
            region = Region(T_pred[:3, 3], np.inf, yaw, heading, height_tolerance=np.inf)
        try:
            found = initialise(
                self.inputs.prior, points, cfg.init, acc, None, cfg.num_threads, region,
                confirm=kind != "local",
            )  # fmt: skip
        except InitialisationError as refused:  # nothing fits, or not without doubt
            log.debug("relocalisation (%s) refused: %s", kind, refused)
            return None
        if found.tentative:  # another place fits nearly as well
            return None
        found.method = f"relocalised ({kind})"
        return found

    def _bridge_held(self, points: FloatArray, T_pred: FloatArray) -> InitResult | None:
        """The prediction refined, if it stays within the tracking's gate and passes the
        initialisation's tests (fit, rmse, pulled back along every axis); else None."""
        cfg = self.inputs.cfg
        try:
            found = initialise(self.inputs.prior, points, cfg.init, None, T_pred, cfg.num_threads)
        except InitialisationError:
            return None
        xi = tangent(T_pred, found.T)
        near = np.linalg.norm(xi[3:]) <= cfg.tracking.gate_trans
        near = near and np.linalg.norm(xi[:3]) <= cfg.tracking.gate_rot
        if not near or found.degenerate_axes:
            return None
        found.method = "relocalised (local)"
        return found
