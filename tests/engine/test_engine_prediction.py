"""The next frame's pose prediction: IMU preintegration once the velocity state is settled."""

from __future__ import annotations

import numpy as np

from paloc.io.types import ImuData


def test_next_pose_comes_from_the_imu_once_the_velocity_is_settled():
    """The odometry increment says 'no motion' (a front end sliding in a corridor); the
    preintegrated IMU of a body gliding at 1 m/s says 0.1 m, and that is the prediction."""
    import gtsam

    from paloc.engine.config import ImuConfig
    from paloc.engine.imu_factor import preintegrate, preintegration_params
    from paloc.engine.prediction import predict

    class Settled:  # the graph's estimate of frame k: at the origin, 1 m/s along x
        def pose(self, k):
            return np.eye(4)

        def velocity(self, k):
            return np.array([1.0, 0.0, 0.0])

        def bias(self, k):
            return gtsam.imuBias.ConstantBias()

    t = np.arange(0, 0.1001, 1 / 400)
    imu = ImuData(t, np.tile([0.0, 0.0, 9.81], (len(t), 1)), np.zeros((len(t), 3)))
    pim = preintegrate(preintegration_params(ImuConfig()), imu, 0.0, 0.1, Settled().bias(0))
    sliding = np.eye(4)
    T = predict(Settled(), 20, sliding, pim, after=10)
    np.testing.assert_allclose(T[:3, 3], [0.1, 0.0, 0.0], atol=1e-6)
    np.testing.assert_allclose(T[:3, :3], np.eye(3), atol=1e-9)
    assert predict(Settled(), 5, sliding, pim, after=10) is sliding  # velocity not settled yet
    assert predict(Settled(), 20, sliding, None, after=10) is sliding  # IMU gap
