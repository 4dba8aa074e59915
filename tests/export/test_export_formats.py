"""Every format ``paloc export`` writes reads back, by our readers and by evo's, to 1e-9; an
uncertified span is flagged in each; poses of another sensor carry its moved covariance."""

from __future__ import annotations

import csv
import subprocess
import sys

import numpy as np
import pytest
from typer.testing import CliRunner

from helpers.export_runs import simulated_sequence, truth_run
from paloc.cli import app
from paloc.errors import ConfigError
from paloc.export.deliver import ExportRequest, deliver
from paloc.export.rig_frame import adjoint, parse_extrinsic
from paloc.io.trajectory_io import read_euroc, read_kitti, read_trajectory, read_tum

BRIDGED = slice(30, 40)


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    root = tmp_path_factory.mktemp("export")
    return truth_run(root, simulated_sequence(root / "sim"), bridged=BRIDGED)


@pytest.fixture(scope="module")
def exported(run, tmp_path_factory):
    out = tmp_path_factory.mktemp("out")
    files = {}
    for fmt, name in (("tum", "gt.tum"), ("kitti", "gt.kitti"), ("euroc", "gt.csv"),
                      ("csv", "gt_sigma.csv"), ("bag", "gt.bag"), ("mcap", "gt.mcap")):  # fmt: skip
        files[fmt] = deliver(run, out / name, ExportRequest(rate=50.0, fmt=fmt))
    return files


def _same(a, b, stamps_atol=1e-9) -> None:
    assert len(a) == len(b)
    assert np.allclose(a.timestamps, b.timestamps, rtol=0, atol=stamps_atol)
    assert np.allclose(a.positions, b.positions, rtol=0, atol=1e-9)
    sign = np.sign(np.sum(a.quaternions * b.quaternions, axis=1))[:, None]
    assert np.allclose(a.quaternions, sign * b.quaternions, rtol=0, atol=1e-9)


def test_our_readers_read_every_format_back(exported) -> None:
    truth = exported["tum"].result.trajectory
    _same(read_tum(exported["tum"].files[0]), truth)
    kitti, times = exported["kitti"].files
    _same(read_kitti(kitti, times), truth)
    _same(read_euroc(exported["euroc"].files[0]), truth, stamps_atol=1e-6)  # ns over float s
    for fmt in ("bag", "mcap"):
        path = exported[fmt].files[0]
        _same(read_trajectory(path, "bag", topic="/paloc/odometry"), truth, stamps_atol=1e-6)
        tf = read_trajectory(path, "bag", topic="/tf:map:imu_ground_truth")
        _same(tf, truth, stamps_atol=1e-6)


def test_evo_reads_every_format_back(exported) -> None:
    from evo.tools import file_interface as evo
    from rosbags.rosbag1 import Reader as Ros1Reader
    from rosbags.rosbag2 import Reader as Ros2Reader

    truth = exported["tum"].result.trajectory

    def check(traj, stamps_atol=1e-9) -> None:
        assert np.allclose(traj.timestamps, truth.timestamps, rtol=0, atol=stamps_atol)
        assert np.allclose(traj.positions_xyz, truth.positions, rtol=0, atol=1e-9)
        q = traj.orientations_quat_wxyz[:, [1, 2, 3, 0]]
        sign = np.sign(np.sum(q * truth.quaternions, axis=1))[:, None]
        assert np.allclose(q, sign * truth.quaternions, rtol=0, atol=1e-9)

    check(evo.read_tum_trajectory_file(str(exported["tum"].files[0])))
    check(evo.read_euroc_csv_trajectory(str(exported["euroc"].files[0])), stamps_atol=1e-6)
    poses = evo.read_kitti_poses_file(str(exported["kitti"].files[0]))
    assert np.allclose(np.array(poses.poses_se3)[:, :3, 3], truth.positions, atol=1e-9)
    for fmt, reader in (("bag", Ros1Reader), ("mcap", Ros2Reader)):
        with reader(exported[fmt].files[0]) as bag:
            check(evo.read_bag_trajectory(bag, "/paloc/odometry"), stamps_atol=1e-6)


def test_the_uncertified_span_is_flagged_in_every_format(run, exported) -> None:
    result = exported["tum"].result
    frames = read_tum(run / "trajectory.tum").timestamps
    flagged = result.trajectory.timestamps[result.status != "certified"]
    assert flagged.min() > frames[BRIDGED.start - 1] and flagged.max() < frames[BRIDGED.stop]
    span = f"  {flagged.min():.9f} {flagged.max():.9f} bridged"
    for fmt in ("tum", "kitti", "euroc", "csv"):
        text = exported[fmt].files[0].read_text()
        assert "# uncertified spans: 1 (t_first t_last status):\n# " + span + "\n" in text, fmt
    with open(exported["csv"].files[0], newline="") as fh:
        rows = list(csv.DictReader(line for line in fh if not line.startswith("#")))
    assert [r["status"] for r in rows] == list(result.status)
    assert all(float(r["sigma_z_m"]) > 0 for r in rows)
    from rosbags.highlevel import AnyReader

    for fmt in ("bag", "mcap"):
        with AnyReader([exported[fmt].files[0]]) as bag:
            conns = [c for c in bag.connections if c.topic == "/paloc/status"]
            statuses = [bag.deserialize(raw, c.msgtype).data for c, _, raw in bag.messages(conns)]
        assert statuses == list(result.status)


def test_another_sensors_poses_and_covariance(run, tmp_path) -> None:
    import gtsam

    T = parse_extrinsic("0.1 -0.05 0.2 0.0 0.0 0.3826834 0.9238795")
    imu = deliver(run, tmp_path / "imu.tum", ExportRequest(rate=20.0)).result
    cam = deliver(
        run,
        tmp_path / "cam.tum",
        ExportRequest(rate=20.0, extrinsic="0.1 -0.05 0.2 0 0 0.3826834 0.9238795"),
    ).result
    assert np.allclose(cam.trajectory.matrices(), imu.trajectory.matrices() @ T, atol=1e-12)
    Ad = gtsam.Pose3(np.linalg.inv(T)).AdjointMap()
    assert np.allclose(adjoint(np.linalg.inv(T)), Ad)
    assert np.allclose(cam.covariance, Ad @ imu.covariance @ Ad.T, rtol=1e-10, atol=0)
    lidar = deliver(run, tmp_path / "lidar.tum", ExportRequest(rate=20.0, frame="lidar")).result
    assert not np.allclose(lidar.trajectory.positions, imu.trajectory.positions)


@pytest.mark.parametrize(
    "text, problem",
    [
        ("1 2 3", "3 numbers"),
        ("1000 0 0 0 0 1000 0 0 0 0 1000 0 0 0 0 1", "not a rotation"),
        ("1 0 0 0 0 1 0 0 0 0 1 0 0 0 1 1", "last row"),
        ("0 0 0 0 0 0 0", "quaternion"),
    ],
)
def test_an_extrinsic_that_is_not_rigid_is_refused(text: str, problem: str) -> None:
    with pytest.raises(ConfigError, match=problem):
        parse_extrinsic(text)


def test_the_cli_writes_and_refuses_in_one_line(run, tmp_path) -> None:
    runner = CliRunner()
    ok = runner.invoke(
        app, ["export", str(run), "--rate", "100", "--out", str(tmp_path / "gt.tum")]
    )
    assert ok.exit_code == 0, ok.output
    assert "certified, between frames by IMU) in frame imu" in ok.output
    bad = subprocess.run(
        [sys.executable, "-m", "paloc.cli", "export", str(run), "--rate", "0", "--out", "x.tum"],
        capture_output=True,
        text=True,
        timeout=120,
        cwd=tmp_path,
    )
    assert bad.returncode == 2
    assert bad.stderr.strip().splitlines() == ["error: rate: 0.0 Hz is not in (0, 2000]"]
    assert not (tmp_path / "x.tum").exists()
