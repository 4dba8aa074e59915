"""Trajectory files with repeated timestamps, as real ground-truth files have them.

TUM RGB-D ground truth and EuRoC estimates contain a stamp written twice. evo reads such a file
and keeps every line; here the files are read by evo's own readers and by ours, and the
association, APE and RPE must agree to 1e-9 (``test_eval_evo`` compares the metrics on
in-memory trajectories without repeats). A stamp that goes back in time is refused.
"""

from __future__ import annotations

import copy
from pathlib import Path

import numpy as np
import pytest
from evo.core import metrics as evo_metrics
from evo.core import sync
from evo.main_ape import ape as evo_ape
from evo.main_rpe import rpe as evo_rpe
from evo.tools import file_interface

from helpers.evo import STATS, make_pair
from paloc.core.trajectory import Trajectory
from paloc.errors import InputFileError
from paloc.eval.options import TrajectoryEvalOptions
from paloc.eval.runner import evaluate_trajectory_files
from paloc.io.trajectory_io import read_trajectory

PR, Unit = evo_metrics.PoseRelation, evo_metrics.Unit


def with_repeats(traj: Trajectory, seed: int) -> Trajectory:
    """Some poses written twice (identical lines) and some stamps reused by the next pose
    (a new pose at the same time), at the start, inside and at the end."""
    rng = np.random.default_rng(seed)
    n = len(traj)
    t = traj.timestamps.copy()
    inner = rng.choice(np.arange(2, n - 2), 6, replace=False)
    copies = np.sort(np.concatenate([[0, n - 1], inner[:3]]))  # exact duplicate lines
    for i in inner[3:]:  # pose i takes the stamp of pose i - 1
        t[i] = t[i - 1]
    order = np.sort(np.concatenate([np.arange(n), copies]))
    return Trajectory(t, traj.positions, traj.quaternions).subset(order)


def write_tum_lines(path: Path, tr: Trajectory) -> None:
    rows = np.column_stack([tr.timestamps, tr.positions, tr.quaternions])
    np.savetxt(path, rows, fmt="%.9f", header="timestamp tx ty tz qx qy qz qw")


def write_euroc_lines(path: Path, tr: Trajectory) -> None:
    ns = np.round(tr.timestamps * 1e9).astype(np.int64)
    body = np.column_stack([tr.positions, tr.quaternions_wxyz])
    lines = ["#timestamp [ns],p_x [m],p_y [m],p_z [m],q_w [],q_x [],q_y [],q_z []"]
    lines += [f"{k}," + ",".join(f"{v:.12f}" for v in row) for k, row in zip(ns, body, strict=True)]
    path.write_text("\n".join(lines) + "\n")


@pytest.fixture
def files(tmp_path: Path, request) -> tuple[Path, Path]:
    """A TUM reference and an estimate (TUM or EuRoC), both with repeated stamps."""
    ref, est = make_pair(21)
    ref, est = with_repeats(ref, 1), with_repeats(est, 2)
    ref_path, est_path = tmp_path / "groundtruth.txt", tmp_path / f"est.{request.param}"
    write_tum_lines(ref_path, ref)
    (write_euroc_lines if request.param == "csv" else write_tum_lines)(est_path, est)
    return ref_path, est_path


def evo_read(path: Path):
    if path.suffix == ".csv":
        return file_interface.read_euroc_csv_trajectory(str(path))
    return file_interface.read_tum_trajectory_file(str(path))


@pytest.mark.parametrize("files", ["tum", "csv"], indirect=True)
@pytest.mark.parametrize(
    "align,rpe_unit,delta", [("se3", "f", 1), ("sim3", "m", 2.0), ("none", "f", 5)]
)
def test_repeated_stamps_score_as_evo(files, align: str, rpe_unit: str, delta: float) -> None:
    ref_path, est_path = files
    ref_evo, est_evo = evo_read(ref_path), evo_read(est_path)
    ref_ours, est_ours = read_trajectory(ref_path), read_trajectory(est_path)
    assert len(ref_ours) == ref_evo.num_poses and len(est_ours) == est_evo.num_poses
    assert ref_ours.repeated_stamps == 8 and est_ours.repeated_stamps == 8

    opts = TrajectoryEvalOptions(
        align=align, t_max_diff=0.03, rpe_deltas=(delta,), rpe_unit=rpe_unit
    )
    report, ev = evaluate_trajectory_files(ref_path, est_path, opts, plots=False)
    r, e = sync.associate_trajectories(ref_evo, est_evo, max_diff=0.03)
    np.testing.assert_array_equal(ev.association.ref.timestamps, r.timestamps)
    np.testing.assert_allclose(ev.association.est.timestamps, e.timestamps, rtol=0, atol=1e-9)
    # repeated reference stamps are paired more than once, so the counts must agree too
    assert len(np.unique(ev.association.ref_index)) < ev.association.n_matched == r.num_poses
    assert report["trajectory"]["association"]["repeated_stamps"] == {"reference": 8, "estimate": 8}
    kw = {"align": align in ("se3", "sim3"), "correct_scale": align == "sim3"}
    unit = Unit.frames if rpe_unit == "f" else Unit.meters
    for ours_key, rel in (
        ("translation", PR.translation_part),
        ("rotation_angle_deg", PR.rotation_angle_deg),
    ):
        theirs = evo_ape(copy.deepcopy(r), copy.deepcopy(e), rel, **kw)
        np.testing.assert_allclose(
            ev.ape[ours_key].error, theirs.np_arrays["error_array"], rtol=1e-9, atol=1e-9
        )
        for stat in STATS:
            assert ev.ape[ours_key].stats[stat] == pytest.approx(
                theirs.stats[stat], rel=1e-9, abs=1e-9
            )
        theirs = evo_rpe(
            copy.deepcopy(r), copy.deepcopy(e), rel, delta=delta, delta_unit=unit, **kw
        )
        ours = ev.rpe[ours_key][0]
        assert len(ours.error) == len(theirs.np_arrays["error_array"]) > 10
        np.testing.assert_allclose(
            ours.error, theirs.np_arrays["error_array"], rtol=1e-9, atol=1e-9
        )


def test_repeated_stamps_in_kitti_times_file(tmp_path: Path) -> None:
    """KITTI poses with a times file that repeats a stamp: paired as the TUM equivalent."""
    ref, est = make_pair(23)
    ref, est = with_repeats(ref, 3), with_repeats(est, 4)
    tum_ref, tum_est = tmp_path / "ref.tum", tmp_path / "est.tum"
    write_tum_lines(tum_ref, ref)
    write_tum_lines(tum_est, est)
    kitti, times = tmp_path / "est.kitti", tmp_path / "times.txt"
    np.savetxt(kitti, est.matrices()[:, :3, :].reshape(-1, 12), fmt="%.12f")
    np.savetxt(times, est.timestamps, fmt="%.9f")
    opts = TrajectoryEvalOptions(align="se3", t_max_diff=0.03)
    via_kitti, _ = evaluate_trajectory_files(tum_ref, kitti, opts, est_times=times, plots=False)
    via_tum, _ = evaluate_trajectory_files(tum_ref, tum_est, opts, plots=False)
    theirs = evo_ape(
        *sync.associate_trajectories(evo_read(tum_ref), evo_read(tum_est), max_diff=0.03),
        PR.translation_part,
        align=True,
    )
    for report in (via_kitti, via_tum):
        assert report["trajectory"]["association"]["repeated_stamps"]["estimate"] == 8
        assert report["trajectory"]["ape"]["translation"]["rmse"] == pytest.approx(
            theirs.stats["rmse"], rel=1e-9
        )


def test_stamp_going_back_is_refused_with_the_line(tmp_path: Path) -> None:
    path = tmp_path / "back.txt"
    path.write_text(
        "# t x y z qx qy qz qw\n1.0 0 0 0 0 0 0 1\n1.0 0 0 0 0 0 0 1\n"
        "2.0 0 0 0 0 0 0 1\n1.5 0 0 0 0 0 0 1\n"
    )
    with pytest.raises(
        InputFileError,
        match=r"line 5: timestamp 1.500000000 s is before the "
        r"previous 2.000000000 s",
    ) as info:
        read_trajectory(path)
    assert str(path) in str(info.value) and "\n" not in str(info.value)
    path.write_text("1 0 0 0 0 0 0 1\n1 0 0 0 0 0 0 1\n")  # repeats only: accepted
    assert read_trajectory(path).repeated_stamps == 1


def test_interpolation_at_a_repeated_end_stamp_as_evo() -> None:
    """Clamped at an end whose stamp repeats, evo takes the earlier of the two poses."""
    from evo.core.trajectory import PoseTrajectory3D

    t = np.array([0.0, 0.0, 1.0, 2.0, 2.0])
    pos = np.arange(15.0).reshape(5, 3)
    quats = np.tile([0.0, 0.0, 0.0, 1.0], (5, 1))
    ours = Trajectory(t, pos, quats).interpolate(np.array([-1.0, 0.0, 0.5, 2.0, 3.0]))
    theirs = PoseTrajectory3D(pos, quats[:, [3, 0, 1, 2]], t).interpolate(
        np.array([-1.0, 0.0, 0.5, 2.0, 3.0])
    )
    np.testing.assert_allclose(ours.positions, theirs.positions_xyz, atol=1e-12)
