"""Stationary detection (IMU AND odometry) and the stop tracker that debounces it."""

from __future__ import annotations

import numpy as np

from paloc.engine.config import ZuptConfig
from paloc.engine.zupt import StopTracker, ZuptDecision, detect
from paloc.io.types import ImuData


def _imu(rng: np.random.Generator, gyr_rate: float = 0.0, n: int = 40) -> ImuData:
    t = np.arange(n) / 400.0
    acc = np.array([0.0, 0.0, 9.81]) + 0.01 * rng.standard_normal((n, 3))
    gyr = np.array([0.0, 0.0, gyr_rate]) + 7e-4 * rng.standard_normal((n, 3))
    return ImuData(t, acc, gyr)


def _still(flag: bool) -> ZuptDecision:
    return ZuptDecision(flag, flag, flag, np.array([0.0, 0.0, 9.81]))


def test_detect_needs_quiet_imu_and_still_odometry():
    rng = np.random.default_rng(0)
    cfg = ZuptConfig()
    moved = np.eye(4)
    moved[0, 3] = 0.02
    assert detect(cfg, _imu(rng), np.eye(4)).stationary
    assert not detect(cfg, _imu(rng), moved).stationary  # odometry says moving
    assert not detect(cfg, _imu(rng, gyr_rate=0.2), np.eye(4)).stationary  # turning in place
    assert not detect(cfg.model_copy(update={"enabled": False}), _imu(rng), np.eye(4)).stationary


def test_detect_ignores_odometry_along_free_directions():
    rng = np.random.default_rng(1)
    slide = np.eye(4)
    slide[0, 3] = 0.03  # the front end slides along a corridor axis it cannot see
    free = np.zeros((6, 1))
    free[3, 0] = 1.0  # tangent x translation
    assert not detect(ZuptConfig(), _imu(rng), slide).stationary
    assert detect(ZuptConfig(), _imu(rng), slide, free).stationary


def _released(tracker: StopTracker, flags: list[int]) -> list[list[int]]:
    return [[k for k, _ in tracker.push(k, _still(bool(f)))] for k, f in enumerate(flags)]


def test_stop_tracker_drops_runs_shorter_than_both_margins():
    assert all(r == [] for r in _released(StopTracker(2), [0, 1, 0, 1, 1, 1, 1, 0, 1, 0]))


def test_stop_tracker_trims_both_ends_of_a_stop():
    out = _released(StopTracker(2), [0, 1, 1, 1, 1, 1, 1, 1, 0, 1])
    # run 1..7: frames 1-2 (approach) and 6-7 (start of the motion) get no factor; frame k is
    # released when frame k + 2 is still
    assert out == [[], [], [], [], [], [3], [4], [5], [], []]


def test_stop_tracker_without_margin_is_the_raw_detector():
    assert _released(StopTracker(0), [1, 0, 1]) == [[0], [], [2]]


def test_stillness_from_the_map_factor_leaves_out_its_weak_directions():
    """Two map factors at a still platform: the along-corridor position is barely observed
    (information 1 % of the strongest) and jitters by 1.5 cm between frames, which is not
    motion; 1.5 cm across the corridor is."""
    from paloc.engine.map_factor import MapMatch
    from paloc.engine.zupt import frame_motion

    rng = np.random.default_rng(2)
    info = np.diag([4e6, 4e6, 4e6, 1e3, 1e5, 1e5])  # rot (rad), trans (m): x weak
    T = np.eye(4)
    jitter, across = np.eye(4), np.eye(4)
    jitter[0, 3] = across[1, 3] = 0.015
    prev = MapMatch("full", T, info, 500, 0.9, 0.01, None)
    for T_now, still in ((jitter, True), (across, False)):
        now = MapMatch("full", T_now, info, 500, 0.9, 0.01, None)
        delta, weak = frame_motion(now, prev, np.eye(4), 3.0, ZuptConfig())
        assert detect(ZuptConfig(), _imu(rng), delta, weak).stationary is still
    odometry_slide = jitter  # without a map factor the front end's motion is tested
    delta, _ = frame_motion(None, prev, odometry_slide, 3.0, ZuptConfig())
    assert not detect(ZuptConfig(), _imu(rng), delta).stationary
