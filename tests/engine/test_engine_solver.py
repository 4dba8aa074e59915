"""The factor graph on a long bridge: 12 s of walking held by odometry and IMU alone, no map.

The absolute position of the newest states drifts (0.1-0.2 m after 10 s) while the IMU's
rotation preintegration stays stiff (3e-5 rad a frame): in ISAM2's root clique the last Cholesky
pivot ends up 2^12 times below the one before it, and gtsam's Cholesky calls that an
indeterminate system, though the system is well posed (QR, and numpy's Cholesky, solve it).
The graph eliminates by QR; with Cholesky it meets the failure and goes on in a new segment.
"""

from __future__ import annotations

import gtsam
import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from paloc.engine.config import EngineConfig
from paloc.engine.graph import PalocGraph
from paloc.engine.imu_factor import preintegration_params

RATE = 400  # Hz
SECONDS = 12.0
IMU = {"acc_noise": 1.15e-3, "gyr_noise": 5.08e-5}  # the simulator's IMU (a good MEMS)


def _motion(t: float) -> np.ndarray:
    """A walk on a 5 m circle at 1.4 m/s, with a step's bob and sway."""
    w = 1.4 / 5.0
    T = np.eye(4)
    T[:3, 3] = [5 * np.cos(w * t), 5 * np.sin(w * t), 0.03 * np.sin(2 * np.pi * 1.8 * t)]
    sway = [w * t + np.pi / 2, 0.02 * np.sin(2 * np.pi * 0.9 * t), 0.02 * np.sin(3.6 * np.pi * t)]
    T[:3, :3] = Rotation.from_euler("zyx", sway).as_matrix()
    return T


def _imu(t: float, h: float = 1e-4, g: float = 9.81) -> tuple[np.ndarray, np.ndarray]:
    """Exact specific force and rate at t (central differences)."""
    T0, T1, T2 = _motion(t - h), _motion(t), _motion(t + h)
    acc = (T2[:3, 3] - 2 * T1[:3, 3] + T0[:3, 3]) / h**2
    gyr = Rotation.from_matrix(T1[:3, :3].T @ T2[:3, :3]).as_rotvec() / h
    return T1[:3, :3].T @ (acc + [0.0, 0.0, g]), gyr


def _bridge(cfg: EngineConfig) -> PalocGraph:
    """Frame by frame as tracking adds them: odometry and IMU links, one update each."""
    params = preintegration_params(cfg.imu)
    graph = PalocGraph(cfg, use_imu=True)
    graph.add_first(0.0, _motion(0.0))
    for k in range(1, int(SECONDS * 10) + 1):
        t0, t1 = 0.1 * (k - 1), 0.1 * k
        pim = gtsam.PreintegratedImuMeasurements(params, gtsam.imuBias.ConstantBias())
        for i in range(RATE // 10):
            pim.integrateMeasurement(*_imu(t0 + (i + 0.5) / RATE), 1.0 / RATE)
        delta = np.linalg.inv(_motion(t0)) @ _motion(t1)
        T_prev = graph.pose(k - 1)
        T_guess = T_prev @ delta
        graph.add_frame(t1, T_guess, delta, (T_guess[:3, 3] - T_prev[:3, 3]) / 0.1, pim)
        graph.update()
    return graph


def _truth_error(graph: PalocGraph) -> float:
    truth = np.stack([_motion(0.1 * k)[:3, 3] for k in range(graph.n)])
    return float(np.linalg.norm(graph.poses()[:, :3, 3] - truth, axis=1).max())


@pytest.fixture(scope="module")
def qr() -> PalocGraph:
    return _bridge(EngineConfig.model_validate({"imu": IMU}))


def test_a_long_bridge_stays_solvable(qr):
    assert qr.graph.size() > 0 and not qr.recoveries and not qr.segments
    assert "solver_restart" not in qr.stats.factors
    info = qr.smooth()
    assert info["batch"] and "fallback" not in info
    cov, warnings = qr.covariances()
    assert not warnings and np.isfinite(cov).all()
    sigma = np.sqrt(np.linalg.eigvalsh(cov[:, 3:, 3:])[:, -1])
    assert sigma[-1] > 0.1 > sigma[10]  # the bridge's drift, honestly large at the end
    assert _truth_error(qr) < 0.01


def test_with_cholesky_the_bridge_fails_and_goes_on_in_a_new_segment():
    """The failure is gtsam's Cholesky test, not the problem: the same graph with Cholesky
    fails late in the bridge, however it is stabilised, and the graph goes on in a new
    segment from the last good state."""
    graph = _bridge(
        EngineConfig.model_validate({"imu": IMU, "graph": {"factorization": "cholesky"}})
    )
    assert graph.stats.factors["solver_restart"] == 3  # three stabilised restarts, no help
    assert len(graph.recoveries) == 1 and graph.recoveries[0]["solved"]
    failure = graph.recoveries[0]
    assert "Indeterminate linear system" in failure["error"] and failure["t"] > 5.0
    assert [s.first for s in graph.segments] == [0] and graph.segment_first == failure["frame"]
    info = graph.smooth()
    assert info["segments"] == 2 and "fallback" not in info
    cov, warnings = graph.covariances()
    assert not warnings and np.isfinite(cov).all()
    assert _truth_error(graph) < 0.01
