"""Trajectory files and bags: round trips, evo's readers agree, bad files give one-line errors."""

from __future__ import annotations

import numpy as np
import pytest
from evo.tools import file_interface
from rosbags.typesys import get_types_from_msg
from scipy.spatial.transform import Rotation

from paloc.core.trajectory import Trajectory
from paloc.errors import InputFileError, PalocError
from paloc.io.bag_writer import BagWriter
from paloc.io.trajectory_io import (
    read_euroc,
    read_kitti,
    read_trajectory,
    read_tum,
    write_kitti,
    write_tum,
)


def random_traj(n: int = 30, seed: int = 0, t0: float = 1.7e9) -> Trajectory:
    rng = np.random.default_rng(seed)
    t = t0 + np.cumsum(rng.uniform(0.05, 0.15, n))
    return Trajectory(t, rng.normal(0, 20, (n, 3)), Rotation.random(n, random_state=seed).as_quat())


def same_poses(a: Trajectory, b: Trajectory, atol: float = 1e-9) -> None:
    np.testing.assert_allclose(a.matrices(), b.matrices(), atol=atol)


def test_tum_round_trip_and_evo_reads_it(tmp_path) -> None:
    tr = random_traj()
    path = tmp_path / "a.txt"
    write_tum(path, tr)
    back = read_tum(path)
    np.testing.assert_allclose(back.timestamps, tr.timestamps, atol=1e-9, rtol=0)
    same_poses(back, tr)
    evo = file_interface.read_tum_trajectory_file(str(path))
    np.testing.assert_allclose(evo.positions_xyz, back.positions, atol=1e-12)
    np.testing.assert_allclose(
        np.abs(np.sum(evo.orientations_quat_wxyz * back.quaternions_wxyz, axis=1)), 1.0, atol=1e-12
    )


def test_kitti_round_trip_with_times(tmp_path) -> None:
    tr = random_traj()
    write_kitti(tmp_path / "k.txt", tr, tmp_path / "times.txt")
    back = read_kitti(tmp_path / "k.txt", tmp_path / "times.txt")
    same_poses(back, tr)
    np.testing.assert_allclose(back.timestamps, tr.timestamps, atol=1e-9, rtol=0)
    no_times = read_trajectory(tmp_path / "k.txt")  # format detected from 12 columns
    np.testing.assert_array_equal(no_times.timestamps, np.arange(len(tr)))


def test_euroc_csv(tmp_path) -> None:
    tr = random_traj(t0=1.4e9)
    ns = np.round(tr.timestamps * 1e9).astype(np.int64)
    q = tr.quaternions_wxyz
    lines = [
        "#timestamp, p_RS_R_x [m], p_RS_R_y [m], p_RS_R_z [m], q_RS_w [], q_RS_x [], "
        "q_RS_y [], q_RS_z [], v_RS_R_x [m s^-1]"
    ]
    lines += [
        f"{ns[i]},{','.join(f'{v:.12g}' for v in (*tr.positions[i], *q[i]))},0.1"
        for i in range(len(tr))
    ]
    path = tmp_path / "data.csv"
    path.write_text("\n".join(lines) + "\n")
    back = read_trajectory(path)
    same_poses(back, tr, atol=1e-8)
    evo = file_interface.read_euroc_csv_trajectory(str(path))
    np.testing.assert_allclose(back.timestamps, evo.timestamps, rtol=0, atol=1e-6)
    assert read_euroc(path).source == str(path)


@pytest.mark.parametrize(
    "content,match",
    [
        ("1 2 3 4 5 6 7 1\n2 2 3 x 5 6 7 1\n", "line 2: 'x' is not a number"),
        ("1 2 3 4 5 6 7 1\n# comment\n2 2 3 4 5 6 7\n", "line 3: 7 values, expected 8"),
        ("1 0 0 0 0 0 0 1\n0.5 0 0 0 0 0 0 1\n", r"line 2: timestamp 0.500000000 s is before"),
        ("1 2 3 4 5 6 7 1 # inline\n", "line 1: 10 values, expected 8"),
        ("1 0 0 0 0 0 0 1\n2 0 0 nan 0 0 0 1\n", "line 2: non-finite"),
        ("1 0 0 0 0 0 0 0\n", "line 1: zero quaternion"),
        ("# only a comment\n", "no poses found"),
    ],
)
def test_tum_errors_name_file_and_line(tmp_path, content: str, match: str) -> None:
    path = tmp_path / "bad.txt"
    path.write_text(content)
    with pytest.raises(InputFileError, match=match) as info:
        read_tum(path)
    assert str(path) in str(info.value) and "\n" not in str(info.value)


def test_other_read_errors(tmp_path) -> None:
    with pytest.raises(InputFileError, match="file not found"):
        read_trajectory(tmp_path / "missing.txt")
    (tmp_path / "five.txt").write_text("1 2 3 4 5\n")
    with pytest.raises(InputFileError, match="first data line has 5 values"):
        read_trajectory(tmp_path / "five.txt")
    (tmp_path / "k.txt").write_text(" ".join(["2"] * 12) + "\n")
    with pytest.raises(InputFileError, match="line 1: rotation part is not orthonormal"):
        read_kitti(tmp_path / "k.txt")
    write_kitti(tmp_path / "k2.txt", random_traj(5))
    (tmp_path / "t.txt").write_text("1\n2\n")
    with pytest.raises(InputFileError, match="2 timestamps for 5 poses"):
        read_kitti(tmp_path / "k2.txt", tmp_path / "t.txt")


def test_trajectory_validation() -> None:
    t = np.arange(4.0)
    with pytest.raises(PalocError, match="non-finite positions"):
        Trajectory(
            t,
            np.array([[0, 0, 0], [0, np.nan, 0], [0, 0, 0], [0, 0, 0]]),
            np.tile([0, 0, 0, 1.0], (4, 1)),
        )
    with pytest.raises(PalocError, match="timestamps must not decrease: pose 2 at 0.5"):
        Trajectory(np.array([0, 1, 0.5, 2.0]), np.zeros((4, 3)), np.tile([0, 0, 0, 1.0], (4, 1)))
    assert (
        Trajectory(
            np.array([0, 1, 1, 2.0]), np.zeros((4, 3)), np.tile([0, 0, 0, 1.0], (4, 1))
        ).repeated_stamps
        == 1
    )
    with pytest.raises(PalocError, match=r"expected \(4, 3\)"):
        Trajectory(t, np.zeros((3, 3)), np.tile([0, 0, 0, 1.0], (4, 1)))
    T = random_traj(10).matrices()
    same_poses(
        Trajectory.from_matrices(np.arange(10.0), T), Trajectory.from_matrices(np.arange(10.0), T)
    )
    np.testing.assert_allclose(
        Trajectory.from_matrices(np.arange(10.0), T).matrices(), T, atol=1e-12
    )


def _pose(p, q) -> dict:
    return {
        "position": dict(zip("xyz", p, strict=True)),
        "orientation": dict(zip("xyzw", q, strict=True)),
    }


@pytest.mark.parametrize("fmt,name", [("ros1", "poses.bag"), ("mcap", "poses_mcap")])
def test_bag_topics(tmp_path, fmt: str, name: str) -> None:
    tr = random_traj(12, t0=1.6e9)
    ns = np.round(tr.timestamps * 1e9).astype(np.int64)
    path = tmp_path / name
    with BagWriter(path, fmt) as w:
        if "tf2_msgs/msg/TFMessage" not in w.typestore.fielddefs:  # the ROS1 store lacks it
            w.typestore.register(
                get_types_from_msg(
                    "geometry_msgs/TransformStamped[] transforms", "tf2_msgs/msg/TFMessage"
                )
            )
        for k in range(len(tr)):
            pose = _pose(tr.positions[k], tr.quaternions[k])
            stamp = int(ns[k])
            w.write("/odom", "nav_msgs/msg/Odometry", stamp, {"pose": {"pose": pose}}, "map")
            w.write("/pose", "geometry_msgs/msg/PoseStamped", stamp, {"pose": pose}, "map")
            w.write(
                "/pwc",
                "geometry_msgs/msg/PoseWithCovarianceStamped",
                stamp,
                {"pose": {"pose": pose}},
                "map",
            )
            tf = {
                "header": {"stamp": stamp, "frame_id": "map"},
                "child_frame_id": "base",
                "transform": {
                    "translation": dict(zip("xyz", tr.positions[k], strict=True)),
                    "rotation": dict(zip("xyzw", tr.quaternions[k], strict=True)),
                },
            }
            other = {**tf, "child_frame_id": "camera"}
            w.write("/tf", "tf2_msgs/msg/TFMessage", stamp, {"transforms": [other, tf]})
    for topic in ("/odom", "/pose", "/pwc", "/tf:map:base"):
        back = read_trajectory(path, topic=topic)
        same_poses(back, tr, atol=1e-9)
        np.testing.assert_allclose(back.timestamps, ns * 1e-9, rtol=0, atol=1e-6)
    if fmt == "ros1":  # evo's own bag reader gives the same poses and stamps
        from rosbags.rosbag1 import Reader

        with Reader(path) as reader:
            theirs = file_interface.read_bag_trajectory(reader, "/odom")
        ours = read_trajectory(path, topic="/odom")
        np.testing.assert_allclose(ours.timestamps, theirs.timestamps, rtol=0, atol=1e-9)
        np.testing.assert_allclose(ours.positions, theirs.positions_xyz, atol=1e-12)
    with pytest.raises(InputFileError, match="topic '/nope' not in bag; pose topics: .*/odom"):
        read_trajectory(path, topic="/nope")
    with pytest.raises(InputFileError, match="frame pairs present: map:base, map:camera"):
        read_trajectory(path, topic="/tf:map:lidar")
    with pytest.raises(InputFileError, match="needs frames"):
        read_trajectory(path, topic="/tf")
    with pytest.raises(InputFileError, match="needs a pose topic"):
        read_trajectory(path)
