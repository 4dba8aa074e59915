"""The simulated IMU is exactly consistent with the GT trajectory; stationary periods are still."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from helpers.imu import integrate_rk4
from paloc.sim.simulate import SimConfig, simulate_sequence


def _read_tum(path):
    d = np.loadtxt(path)
    return d[:, 0], d[:, 1:4], d[:, 4:8]


def _read_imu_bag(path, topic="/imu/data"):
    from rosbags.highlevel import AnyReader

    t, acc, gyr = [], [], []
    with AnyReader([path]) as reader:
        conns = [c for c in reader.connections if c.topic == topic]
        for conn, _, raw in reader.messages(connections=conns):
            m = reader.deserialize(raw, conn.msgtype)
            t.append(m.header.stamp.sec * 1_000_000_000 + m.header.stamp.nanosec)
            acc.append([m.linear_acceleration.x, m.linear_acceleration.y, m.linear_acceleration.z])
            gyr.append([m.angular_velocity.x, m.angular_velocity.y, m.angular_velocity.z])
    return np.array(t, dtype=np.int64), np.array(acc), np.array(gyr)


@pytest.fixture(scope="module", params=["handheld", "quadruped"])
def noiseless_seq(request, tmp_path_factory):
    out = tmp_path_factory.mktemp(f"imu_{request.param}")
    cfg = SimConfig(
        scene="mcr",
        platform=request.param,
        lidar="vlp16",
        seconds=12.0,
        noiseless=True,
        write_map=False,
        seed=3,
    )
    return simulate_sequence(cfg, out)


def test_imu_integrates_back_to_gt(noiseless_seq):
    res = noiseless_seq
    t_ns, acc, gyr = _read_imu_bag(res.files["bag_ros1"])
    tg, pg, qg = _read_tum(res.files["gt_imu"])
    assert len(t_ns) == len(tg) == 12 * 400 + 1
    assert np.all(np.diff(t_ns) == 2_500_000)
    t = (t_ns - t_ns[0]) * 1e-9
    v0 = res.trajectory.velocity(np.array([0.0]))[0]
    # 10 s of integration starting mid-sequence state from GT
    i0 = 400  # t = 1 s
    n = 10 * 400 + 1
    sl = slice(i0, i0 + n)
    v0 = res.trajectory.velocity(t[i0 : i0 + 1])[0]
    t_out, p_out, q_end = integrate_rk4(t[sl], acc[sl], gyr[sl], qg[i0], v0, pg[i0])
    gt = pg[i0 : i0 + n : 2]
    err = np.linalg.norm(p_out - gt, axis=1)
    assert err.max() < 0.01, f"position error {err.max():.4f} m after 10 s"
    # and the trajectory really moves
    assert np.linalg.norm(gt[-1] - gt[0]) > 1.0 or np.ptp(gt, axis=0).max() > 1.0
    dq = Rotation.from_quat(qg[i0 + n - 1]).inv() * Rotation.from_quat(q_end)
    assert dq.magnitude() < 1e-3


def test_stationary_periods(noiseless_seq):
    res = noiseless_seq
    meta = res.metadata
    iv = meta["stationary_intervals_relative"]
    assert len(iv) >= 2
    (a0, b0), (a1, b1) = iv[0], iv[1]
    assert a0 == 0.0 and b0 - a0 >= 3.0
    assert b1 - a1 >= 3.0
    mid = res.config.seconds / 2
    assert a1 < mid < b1 or abs((a1 + b1) / 2 - mid) < 2.0
    imu = res.imu
    t = imu.t
    for a, b in iv:
        m = (t >= a + 1 / 400) & (t <= b)  # the sample at a is the mean of the interval before
        assert m.sum() >= 3 * 400
        assert np.abs(imu.gyr[m]).max() < 1e-12
        assert np.ptp(imu.acc[m], axis=0).max() < 1e-12
        assert abs(np.linalg.norm(imu.acc[m][0]) - 9.81) < 1e-12
        R, p = res.trajectory.pose(t[m])
        assert np.ptp(p, axis=0).max() < 1e-12
        assert np.ptp(R.reshape(-1, 9), axis=0).max() < 1e-12
    # moving in between: speed above 0.3 m/s at some point
    v = np.linalg.norm(res.trajectory.velocity(t), axis=1)
    assert v.max() > 0.3


def test_level_still_imu_reads_plus_g(tmp_path):
    cfg = SimConfig(
        scene="mcr", lidar="vlp16", seconds=8.0, noiseless=True, write_map=False, write_bags=False
    )
    res = simulate_sequence(cfg, tmp_path)
    R, _ = res.trajectory.pose(np.array([0.0]))
    f = res.imu.acc[0]
    np.testing.assert_allclose(R[0] @ f, [0.0, 0.0, 9.81], atol=1e-12)
    assert f[2] > 9.7  # nearly level rig


def test_noise_statistics(tmp_path):
    cfg = SimConfig(scene="mcr", lidar="vlp16", seconds=8.0, write_map=False, write_bags=False)
    res = simulate_sequence(cfg, tmp_path)
    m = res.imu.t < 3.0  # first stationary period
    acc_err = res.imu.acc[m] - res.imu.acc_true[m] - res.imu.acc_bias[m]
    gyr_err = res.imu.gyr[m] - res.imu.gyr_true[m] - res.imu.gyr_bias[m]
    np.testing.assert_allclose(acc_err.std(axis=0), 1.15e-3 * np.sqrt(400), rtol=0.1)
    np.testing.assert_allclose(gyr_err.std(axis=0), 5.08e-5 * np.sqrt(400), rtol=0.1)
    bias = res.metadata["noise"]["imu"]["acc_bias_initial"]
    np.testing.assert_allclose(res.imu.acc_bias[0], bias)


def test_each_sample_is_the_mean_over_its_interval(noiseless_seq):
    """A sample is what a real IMU reports: the mean over the interval ending at its stamp
    (checked against a fine numerical mean), not the value at the stamp, which differs while
    the rig moves."""
    res, dt = noiseless_seq, 1 / 400
    t = res.imu.t[400:1600:37]  # 1-4 s, moving
    sub = t[:, None] - dt + dt * (np.arange(400) + 0.5)[None, :] / 400
    f_sub, w_sub = res.trajectory.imu(sub.ravel(), 9.81)
    i = np.searchsorted(res.imu.t, t)
    np.testing.assert_allclose(
        res.imu.acc_true[i], f_sub.reshape(len(t), 400, 3).mean(1), atol=1e-5
    )
    np.testing.assert_allclose(
        res.imu.gyr_true[i], w_sub.reshape(len(t), 400, 3).mean(1), atol=1e-6
    )
    f_point, _ = res.trajectory.imu(t, 9.81)
    assert np.abs(f_point - res.imu.acc_true[i]).max() > 1e-3
