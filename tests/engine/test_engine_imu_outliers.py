"""IMU saturation and impact spikes: found, replaced or kept, down-weighted, left out of the
stillness test and the start's gravity; and end to end, a handheld walk whose IMU spikes and
clips stays tracked."""

from __future__ import annotations

import csv
import json

import gtsam
import numpy as np
import pytest

from helpers.engine import imu_fault_bag, imu_faults
from paloc.engine.config import EngineConfig, ImuConfig
from paloc.engine.config_loader import load_config
from paloc.engine.imu_factor import preintegrate, preintegration_params
from paloc.engine.imu_outliers import clean, detect
from paloc.engine.inputs import Inputs
from paloc.errors import ConfigError
from paloc.io.types import ImuData

RATE = 400


def _walk(platform: str = "handheld", seconds: float = 12.0, seed: int = 3) -> ImuData:
    """The simulator's IMU on one of its walks (3 s stops, legs of gait in between)."""
    from paloc.sim.imu import ImuNoise, simulate_imu
    from paloc.sim.scenes import build_scene
    from paloc.sim.simulate import SimConfig, build_trajectory

    cfg = SimConfig(scene="mcr", platform=platform, seconds=seconds, seed=seed)
    traj, _ = build_trajectory(cfg, build_scene(cfg.scene))
    s = simulate_imu(traj, RATE, seconds, 9.81, ImuNoise(acc_bias0=(0.01, -0.02, 0.01)), seed)
    return ImuData(s.t, s.acc, s.gyr)


def _turns(seconds: float = 6.0, seed: int = 0) -> ImuData:
    """A still IMU turned fast about every axis: a yaw rate up to 6 rad/s reached in 0.15 s,
    a 4 rad/s roll flick of 0.2 s, and a rate that steps by 1 rad/s from one sample to the
    next (a turn stopped against a hand)."""
    rng = np.random.default_rng(seed)
    t = np.arange(int(seconds * RATE)) / RATE
    gyr = rng.normal(0.0, 5e-3, (len(t), 3))
    ramp = np.clip((t - 1.0) / 0.15, 0, 1) - np.clip((t - 2.0) / 0.15, 0, 1)
    gyr[:, 2] += 6.0 * (0.5 - 0.5 * np.cos(np.pi * ramp))
    gyr[:, 0] += 4.0 * np.sin(np.pi * np.clip((t - 3.0) / 0.2, 0, 1))
    gyr[(t >= 4.0) & (t < 4.5), 1] += 1.0
    acc = rng.normal(0.0, 0.02, (len(t), 3)) + [0.0, 0.0, 9.81]
    acc[:, 0] += 2.5 * np.sin(np.pi * np.clip((t - 1.0) / 1.15, 0, 1))  # centripetal, smooth
    return ImuData(t, acc, gyr)


@pytest.mark.parametrize("platform", ["handheld", "quadruped"])
def test_a_gait_flags_nothing(platform):
    found = detect(_walk(platform), ImuConfig())
    assert not found.flagged.any()


def test_a_stream_of_every_reading_twice_flags_nothing_but_its_clipping():
    """A driver that publishes each reading twice repeats the largest value too: no clip
    level there; clipped at +-1.2 g, the clipped peaks (held longer) are found."""
    imu = _walk()
    twice = lambda x: np.repeat(x[::2], 2, axis=0)[: len(x)]  # noqa: E731
    doubled = ImuData(imu.t, twice(imu.acc), twice(imu.gyr))
    assert not detect(doubled, ImuConfig()).flagged.any()
    clipped = np.clip(doubled.acc, -1.2 * 9.81, 1.2 * 9.81)
    found = detect(ImuData(imu.t, clipped, doubled.gyr), ImuConfig())
    assert np.array_equal(found.acc_saturated, np.abs(clipped) >= 1.2 * 9.81)


def test_fast_turns_flag_nothing():
    found = detect(_turns(), ImuConfig())
    assert not found.flagged.any()


def test_impact_spikes_are_found_and_replaced_by_the_local_level():
    imu = _walk()
    acc, first = imu_faults(imu.t, imu.acc, spikes=20, clip=None, seed=1)
    hit = np.abs(acc - imu.acc) > 1.0  # (M, 3): the spiking axes of 20 one- or two-sample spikes
    assert 20 < hit.any(axis=1).sum() <= 40
    cleaned, found = clean(ImuData(imu.t, acc, imu.gyr), ImuConfig())
    assert np.array_equal(found.acc_spike, hit) and not found.gyr.any()
    assert not found.saturated.any()
    assert found.summary() == {"saturated": 0, "spikes": int(hit.any(axis=1).sum())}
    # the spikes were 150-450 m/s^2; replaced, the samples are within 0.2 m/s^2 of the clean
    # ones, and every other sample is as it was
    assert np.abs(cleaned.acc - imu.acc)[hit].max() < 0.2
    assert np.array_equal(cleaned.acc[~hit], acc[~hit])
    assert np.array_equal(cleaned.gyr, imu.gyr)


def test_small_spikes_and_gyro_spikes_are_found_on_a_still_and_a_turning_imu():
    imu = _turns()
    acc, gyr = imu.acc.copy(), imu.gyr.copy()
    at = np.array([300, 1200, 1500, 2000])  # still, yawing fast, rolling, during the step
    acc[at, 0] += 8.0  # 8 m/s^2: 16 times the spread floor
    gyr[at + 7, 2] -= 3.0  # 3 rad/s (170 deg/s) for one sample
    found = detect(ImuData(imu.t, acc, gyr), ImuConfig())
    assert np.array_equal(np.flatnonzero(found.acc), at)
    assert np.array_equal(np.flatnonzero(found.gyr), at + 7)


def test_a_clipping_accelerometer_is_found_at_its_own_clip_level_and_kept():
    """A walk read through a +-1.2 g accelerometer (the gait's peaks clip), with spikes past
    the clip level too (the clip level is the extreme of the samples that do not spike)."""
    imu = _walk()
    limit = 1.2 * 9.81
    clipped = np.clip(imu.acc, -limit, limit)
    acc, _ = imu_faults(imu.t, clipped, spikes=10, clip=None, seed=2)
    cleaned, found = clean(ImuData(imu.t, acc, imu.gyr), ImuConfig())
    at_clip = np.abs(clipped) >= limit
    assert at_clip.any(axis=1).sum() > 100
    assert np.array_equal(found.acc_saturated, at_clip)
    assert found.summary()["saturated"] == at_clip.any(axis=1).sum()
    # a clipped value is kept (the truth is there or beyond); the spikes are replaced
    kept = at_clip & ~found.acc_spike
    assert np.array_equal(cleaned.acc[kept], acc[kept])
    assert np.array_equal(found.acc_clipped, kept.any(axis=1))
    assert np.abs(cleaned.acc - clipped)[found.acc_spike].max() < 0.5


def test_a_vibration_clipped_at_2_g_is_found():
    imu = _walk()
    acc, _ = imu_faults(imu.t, imu.acc, spikes=0, clip=(4.0, 5.0), clip_g=2.0)
    found = detect(ImuData(imu.t, acc, imu.gyr), ImuConfig())
    t = imu.t - imu.t[0]
    burst = (t >= 4.0) & (t < 5.0)
    assert np.array_equal(found.acc_saturated, np.abs(acc) >= 2.0 * 9.81)
    assert found.saturated[burst].sum() > 200 and not found.flagged[~burst].any()
    assert not found.acc_spike.any()  # a vibration is no spike


def test_values_at_a_given_range_are_saturated():
    imu = _turns()
    cfg = ImuConfig(acc_range=10.5, gyr_range=4.363)  # a range of 10.5 m/s^2, 250 deg/s
    t = imu.t - imu.t[0]
    imu.acc[:, 2] += 1.5 * np.sin(np.pi * np.clip((t - 5.0) / 0.5, 0, 1))  # a lift
    found = detect(imu, cfg)
    assert np.array_equal(found.acc_saturated, np.abs(imu.acc) >= 0.995 * 10.5)
    assert np.array_equal(found.gyr_saturated, np.abs(imu.gyr) >= 0.995 * 4.363)
    assert found.gyr_saturated[:, 2].sum() > 100 and found.acc_saturated.sum() > 100


def test_a_still_imu_in_coarse_steps_is_not_saturated():
    """A still IMU whose coarse steps (a 16-bit +-16 g accelerometer, a +-2000 deg/s gyro)
    repeat its largest value: no clip level that near the median."""
    rng = np.random.default_rng(4)
    n = 4000
    lsb_a, lsb_g = 32 * 9.81 / 65536, np.deg2rad(4000) / 65536
    acc = np.round((rng.normal(0, 0.01, (n, 3)) + [0.1, -0.2, 9.81]) / lsb_a) * lsb_a
    gyr = np.round(rng.normal(0, 1e-3, (n, 3)) / lsb_g) * lsb_g
    found = detect(ImuData(np.arange(n) / RATE, acc, gyr), ImuConfig())
    assert not found.flagged.any()


def test_the_spike_window_must_be_odd():
    with pytest.raises(ConfigError, match="imu.spike_window"):
        load_config(None, None, {"imu": {"spike_window": 8}})


def test_an_interval_with_flagged_samples_gets_a_weaker_imu_factor():
    imu = _turns()
    acc = imu.acc.copy()
    acc[410, 2] += 300.0
    cfg = ImuConfig()
    cleaned, found = clean(ImuData(imu.t, acc, imu.gyr), cfg)
    params, bias = preintegration_params(cfg), gtsam.imuBias.ConstantBias()
    t0, t1 = imu.t[400], imu.t[440]
    plain = preintegrate(params, cleaned, t0, t1, bias)
    weak = preintegrate(params, cleaned, t0, t1, bias, outliers=found, cfg=cfg)
    sig = lambda p: np.sqrt(np.diag(p.preintMeasCov()))  # noqa: E731 [rot, pos, vel]
    assert np.allclose(plain.deltaVij(), weak.deltaVij())  # the same (replaced) samples
    # one sample off by 20 m/s^2 for 2.5 ms: 5 cm/s of velocity
    assert sig(weak)[6:].min() == pytest.approx(0.05, rel=0.05)
    assert sig(plain)[6:].max() < 2e-3
    assert np.allclose(sig(weak)[:3], sig(plain)[:3])  # the gyro was not flagged
    # an interval without flagged samples is left as it was, and the shared params too
    other = preintegrate(params, cleaned, imu.t[800], imu.t[840], bias, outliers=found, cfg=cfg)
    again = preintegrate(params, cleaned, imu.t[800], imu.t[840], bias)
    assert np.array_equal(other.preintMeasCov(), again.preintMeasCov())
    assert np.allclose(params.getAccelerometerCovariance(), np.eye(3) * cfg.acc_noise**2)


def _inputs(imu: ImuData, cfg: EngineConfig, outliers) -> Inputs:
    """``Inputs`` with only what the IMU windows read."""
    return Inputs(
        bag=None, map_path=None, cfg=cfg, reader=None, imu=imu, T_imu_lidar=np.eye(4),
        extrinsic_source="", prior=None, origin=np.zeros(3), map_points_raw=0, scans=0,
        start=None, stop=None, total=0, imu_outliers=outliers,
    )  # fmt: skip


def test_the_stillness_test_and_the_start_gravity_leave_flagged_samples_out():
    from paloc.engine.zupt import detect as still

    imu = _turns()  # still for the first second
    acc = imu.acc.copy()
    acc[200, 1] += 300.0  # a bump while the IMU stands still
    cfg = EngineConfig()
    cleaned, found = clean(ImuData(imu.t, acc, imu.gyr), cfg.imu)
    inputs = _inputs(cleaned, cfg, found)
    gravity = inputs.accel_mean(imu.t[200])  # over 0.5 s
    assert np.linalg.norm(gravity - [0, 0, 9.81]) < 0.01
    raw = _inputs(ImuData(imu.t, acc, imu.gyr), cfg, None).accel_mean(imu.t[200])
    assert abs(raw[1]) > 1.0  # 300 m/s^2 over 200 samples tilts it by 0.15 rad
    t0, t1 = imu.t[180], imu.t[220]
    assert len(inputs.imu_window(t0, t1)) == 39
    assert inputs.imu_flagged(t0, t1) == (1, False)
    # the frame is still with the bump left out, and not with it in
    assert still(cfg.zupt, inputs.imu_window(t0, t1), np.eye(4)).imu_still
    assert not still(cfg.zupt, ImuData(imu.t, acc, imu.gyr).window(t0, t1), np.eye(4)).imu_still


# -- end to end ------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def walk(tmp_path_factory):
    """A 12 s handheld VLP-16 walk in the hall (stops 0-3 s and 6-9 s), its IMU given 20
    impact spikes of 150-450 m/s^2 and a vibration clipped at +-2 g over 4-5 s."""
    from paloc.sim.simulate import SimConfig, simulate_sequence

    root = tmp_path_factory.mktemp("imu-faults")
    cfg = SimConfig(
        scene="mcr", platform="handheld", lidar="vlp16", seconds=12, seed=3, map_resolution=0.05
    )
    simulate_sequence(cfg, root / "sim")
    return root / "sim", imu_fault_bag(root / "sim", root / "faults", spikes=20)


def _faulty_run(walk, out, detection: bool):
    from paloc.engine.pipeline import run
    from paloc.io.trajectory_io import read_tum

    seq, bag = walk
    meta = json.loads((seq / "metadata.json").read_text())["noise"]["imu"]
    imu = {
        "acc_noise": meta["acc_noise_density"],
        "gyr_noise": meta["gyro_noise_density"],
        "outlier_detection": detection,
    }
    r = run(bag, seq / "map.pcd", out, load_config(None, "vlp16", {"imu": imu}))
    with open(out / "diagnostics.csv") as fh:
        rows = [row for row in csv.DictReader(fh) if int(row["frame"]) >= 0]
    gt, est = read_tum(seq / "gt_scans.tum"), read_tum(out / "trajectory.tum")
    i = np.searchsorted(gt.timestamps, est.timestamps - 1e-6)
    return r, rows, np.linalg.norm(est.positions - gt.positions[i], axis=1)


@pytest.mark.slow
def test_a_walk_whose_imu_spikes_and_clips_stays_tracked(walk, tmp_path):
    from paloc.engine.initialization import DegenerateStartError

    r, rows, err = _faulty_run(walk, tmp_path / "detected", True)
    found = r.run_info["imu_outliers"]
    assert found["spikes"] >= 20 and found["saturated"] > 200
    assert found["frames_affected"] == sum(int(row["imu_flagged"] or 0) > 0 for row in rows)
    assert found["frames_affected"] >= 20
    assert {row["track_state"] for row in rows} == {"tracking"}  # never lost, never bridging
    cert = np.array([row["status"] == "certified" for row in rows])
    assert cert.mean() > 0.95 and err[cert].max() < 0.03
    # without the detection the spikes throw the IMU off: tracking is lost and found again,
    # or the start does not even keep tracking
    try:
        r0, rows0, err0 = _faulty_run(walk, tmp_path / "trusted", False)
    except DegenerateStartError:
        return
    assert r0.run_info["imu_outliers"] is None
    assert sum(row["track_state"] != "tracking" for row in rows0) > 20
    assert r0.run_info["quality"]["certified_coverage"] < 0.5
    assert np.sqrt(np.mean(err0**2)) > 5 * np.sqrt(np.mean(err**2))
