"""IMU bias states: one per ``imu.bias_interval``, linked by the random walk over the interval."""

import gtsam
import numpy as np
import pytest
from gtsam.symbol_shorthand import B

from paloc.engine.config import EngineConfig, ImuConfig
from paloc.engine.graph import PalocGraph
from paloc.engine.imu_factor import bias_link_sigmas

ACC_LINK_SIGMA_MIN = ImuConfig().acc_link_sigma_min
GYR_LINK_SIGMA_MIN = ImuConfig().gyr_link_sigma_min


def _still_graph(interval: float, frames: int) -> PalocGraph:
    cfg = EngineConfig.model_validate({"imu": {"bias_interval": interval}})
    graph = PalocGraph(cfg, use_imu=True)
    graph.add_first(0.0, np.eye(4))
    for k in range(1, frames):
        graph.add_frame(0.1 * k, np.eye(4), np.eye(4), np.zeros(3))  # an IMU gap: no pim
        graph.add_zupt(k)
    graph.update()
    return graph


def test_one_bias_state_per_interval():
    graph = _still_graph(1.0, 25)  # 2.4 s at 10 Hz
    assert graph.bias_of == [0] * 10 + [1] * 10 + [2] * 5
    assert graph.stats.factors["bias_walk"] == 2
    assert graph.estimate.exists(B(2)) and not graph.estimate.exists(B(3))
    # frame k reads the state of its interval
    assert isinstance(graph.bias(14), gtsam.imuBias.ConstantBias)


def test_interval_zero_is_one_state_per_frame():
    graph = _still_graph(0.0, 6)
    assert graph.bias_of == [0, 1, 2, 3, 4, 5]
    assert graph.stats.factors["bias_walk"] == 5


@pytest.mark.parametrize(
    ("seconds", "acc", "gyr"),
    [
        (1.0, 3.73e-5, GYR_LINK_SIGMA_MIN),  # STIM300 accelerometer walk is above its floor
        (0.1, ACC_LINK_SIGMA_MIN, GYR_LINK_SIGMA_MIN),  # per frame both are floored
        (100.0, 3.73e-4, 6.51e-6),
    ],
)
def test_link_sigmas_are_the_walk_over_the_interval_with_floors(seconds, acc, gyr):
    cfg = ImuConfig(acc_bias_walk=3.73e-5, gyr_bias_walk=6.51e-7)
    sig = bias_link_sigmas(cfg, seconds)
    assert np.allclose(sig[:3], acc) and np.allclose(sig[3:], gyr)
