"""Where the next frame is expected before its registration, and the back end's velocity.

The IMU predicts the next pose from the newest state once its velocity has settled (the
front end's step slides along what a scan cannot observe); the back end's velocity in the
body frame goes back to the front end's deskew.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from paloc.core.arrays import FloatArray

if TYPE_CHECKING:
    import gtsam

    from paloc.engine.graph import PalocGraph


def predict(
    graph: PalocGraph,
    k: int,
    T_odom: FloatArray | None,
    pim: gtsam.PreintegratedImuMeasurements | None,
    after: int,
) -> FloatArray | None:
    """Pose of the next frame: the IMU prediction from state k once the velocity is settled.

    The odometry increment slides along directions the scan cannot observe (a corridor axis),
    up to a whole frame of motion; the map factor then starts its registration, and keeps its
    prediction along those directions, that far off. The preintegrated IMU is independent of
    the scan geometry. The first ``after`` frames use the odometry: the velocity state still
    carries its prior there.
    """
    if pim is None or k < after:
        return T_odom
    import gtsam

    state = gtsam.NavState(gtsam.Pose3(graph.pose(k)), graph.velocity(k))
    T: FloatArray = pim.predict(state, graph.bias(k)).pose().matrix()
    return T


def body_velocity(
    graph: PalocGraph, k: int, use_imu: bool, stamps: list[float], stamp: float
) -> FloatArray | None:
    """Back-end velocity of frame k in its body frame (IMU state, else pose difference)."""
    if k < 1:
        return None
    R = graph.pose(k)[:3, :3]
    if use_imu:
        v_body: FloatArray = R.T @ graph.velocity(k)
        return v_body
    dt = stamp - stamps[-1] if stamps else 0.0
    if dt <= 0:
        return None
    rel = np.linalg.inv(graph.pose(k - 1)) @ graph.pose(k)
    v_diff: FloatArray = rel[:3, 3] / dt
    return v_diff


@dataclass
class Prediction:
    """Where a frame is expected before its registration, and what that came from."""

    T: FloatArray  # the pose the registration starts from
    T_prev: FloatArray | None = None  # the previous frame's pose (None: the first frame)
    T_imu: FloatArray | None = None  # the IMU's prediction, where it is used
    delta: FloatArray | None = None  # the front end's step (None: restarted, not trusted)
    pim: gtsam.PreintegratedImuMeasurements | None = None  # the IMU since the previous frame
    imu_flagged: int = 0  # IMU samples flagged in the interval

    def columns(self) -> dict[str, object]:
        return {} if self.T_prev is None else {"imu_flagged": self.imu_flagged}
