"""Poses at any stamp: between LiDAR frames by the IMU's motion, held to both frames, within
2 mm / 0.05 deg of the simulator's exact poses at 200 Hz; an uncertified span flagged, the
covariance between its frames', nothing outside the run."""

from __future__ import annotations

import numpy as np
import pytest

from helpers.export_runs import simulated_sequence, truth_run
from paloc.errors import ConfigError, InputFileError
from paloc.export.deliver import ExportRequest, deliver
from paloc.export.resample import resample
from paloc.export.run_result import read_run
from paloc.export.stamps import stamps_at_rate, stamps_from_text
from paloc.io.trajectory_io import read_tum


@pytest.fixture(scope="module")
def sim(tmp_path_factory):
    return simulated_sequence(tmp_path_factory.mktemp("sim"))


def _errors(estimate, truth):
    exact = truth.interpolate(estimate.timestamps)
    mm = 1000 * np.linalg.norm(estimate.positions - exact.positions, axis=1)
    deg = np.degrees(
        np.linalg.norm((estimate.rotations.inv() * exact.rotations).as_rotvec(), axis=1)
    )
    return mm, deg


def test_200_hz_from_the_imu_is_within_2_mm_and_a_twentieth_of_a_degree(sim, tmp_path) -> None:
    run = truth_run(tmp_path, sim)
    truth = read_tum(sim["gt_imu"])  # the simulator's poses at every IMU sample (200 Hz)
    by_imu = deliver(run, tmp_path / "imu.tum", ExportRequest(rate=200.0)).result
    by_slerp = deliver(run, tmp_path / "lin.tum", ExportRequest(rate=200.0, use_imu=False)).result
    assert (by_imu.motion == "imu").all() and (by_slerp.motion == "interpolated").all()
    frames = read_tum(sim["gt_scans"])
    assert len(by_imu.trajectory) == int((frames.timestamps[-1] - frames.timestamps[0]) * 200) + 1
    mm, deg = _errors(by_imu.trajectory, truth)
    assert mm.max() < 2.0 and deg.max() < 0.05, (mm.max(), deg.max())
    lin_mm, lin_deg = _errors(by_slerp.trajectory, truth)
    assert lin_mm.max() > 2 * mm.max() and lin_deg.max() > 2 * deg.max()  # the IMU matters


def test_a_stamp_on_a_frame_is_that_frames_pose_and_covariance(sim, tmp_path) -> None:
    run = read_run(truth_run(tmp_path, sim))
    out = resample(run, run.trajectory.timestamps, imu=None)
    assert np.allclose(out.trajectory.positions, run.trajectory.positions, atol=1e-12)
    assert np.allclose(out.covariance, run.covariance, atol=1e-18)


def test_the_covariance_lies_between_its_frames(sim, tmp_path) -> None:
    run = read_run(truth_run(tmp_path, sim))
    t = run.trajectory.timestamps
    out = resample(run, stamps_at_rate(t[0], t[-1], 200.0))
    k = np.clip(np.searchsorted(t, out.trajectory.timestamps, side="right") - 1, 0, len(t) - 2)
    trace = np.trace(out.covariance, axis1=1, axis2=2)
    lo = np.trace(run.covariance[k], axis1=1, axis2=2)
    hi = np.trace(run.covariance[k + 1], axis1=1, axis2=2)
    assert np.all(trace >= np.minimum(lo, hi) - 1e-18) and np.all(
        trace <= np.maximum(lo, hi) + 1e-18
    )
    assert np.all(np.linalg.eigvalsh(out.covariance) > 0)


def test_a_stamp_touching_an_uncertified_frame_is_not_certified(sim, tmp_path) -> None:
    run = read_run(truth_run(tmp_path, sim, bridged=slice(30, 40)))
    t = run.trajectory.timestamps
    out = resample(run, stamps_at_rate(t[0], t[-1], 100.0))
    q = out.trajectory.timestamps
    certified = out.status == "certified"
    # certified exactly where both neighbouring frames are: up to frame 29 and from frame 40
    assert np.array_equal(certified, (q <= t[29] + 1e-6) | (q >= t[40] - 1e-6))
    assert set(out.status[~certified]) == {"bridged"}


def test_stamps_outside_the_run_or_in_a_gap_get_no_pose(sim, tmp_path) -> None:
    run = read_run(truth_run(tmp_path, sim))
    t = run.trajectory.timestamps
    keep = np.r_[0:20, 26 : len(t)]  # frames 20..25 dropped: a 0.7 s gap
    run.trajectory = run.trajectory.subset(keep)
    run.covariance, run.status = run.covariance[keep], run.status[keep]
    stamps = np.r_[t[0] - 1.0, t[5] + 0.03, t[22], t[-1] + 0.5]
    out = resample(run, stamps)
    assert np.allclose(out.trajectory.timestamps, [t[5] + 0.03])
    assert out.dropped == {"outside": 2, "gap": 1}


def test_stamps_files_rates_and_their_bounds(tmp_path) -> None:
    text = "#timestamp [ns],x\n1700000000005000000,1\n1700000000010000000,2\n"
    assert np.allclose(stamps_from_text(text, "a.csv"), [1700000000.005, 1700000000.010], atol=1e-6)
    assert np.allclose(stamps_from_text("t x\n12.5 1\n13 2\n", "b.txt"), [12.5, 13.0])
    with pytest.raises(InputFileError, match="c.txt: line 2: 'x' is not a stamp"):
        stamps_from_text("1.0\nx\n", "c.txt")
    with pytest.raises(InputFileError, match="no stamps"):
        stamps_from_text("# only a comment\n", "d.txt")
    assert len(stamps_at_rate(0.0, 1.0, 200.0)) == 201
    for bad in (0.0, -5.0, 1e6):
        with pytest.raises(ConfigError, match="rate"):
            stamps_at_rate(0.0, 1.0, bad)
    with pytest.raises(ConfigError, match="stamps"):
        stamps_at_rate(0.0, 1e6, 2000.0)


def test_the_stamps_of_a_topic_of_the_bag(sim, tmp_path) -> None:
    run = truth_run(tmp_path, sim)
    out = deliver(run, tmp_path / "at_lidar.tum", ExportRequest(topic="/velodyne_points"))
    frames = read_tum(sim["gt_scans"])
    assert np.allclose(out.result.trajectory.timestamps, frames.timestamps, rtol=0, atol=1e-6)
    assert np.allclose(out.result.trajectory.positions, frames.positions, atol=1e-9)
    with pytest.raises(InputFileError, match="no topic '/camera'"):
        deliver(run, tmp_path / "x.tum", ExportRequest(topic="/camera"))
    with pytest.raises(ConfigError, match="frame: 'camera' is not linked"):
        deliver(run, tmp_path / "x.tum", ExportRequest(rate=10.0, frame="camera"))
