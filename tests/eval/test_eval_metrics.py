"""Hand-computed cases, time-offset estimation and bad-input messages of the trajectory metrics."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from paloc.core.trajectory import Trajectory
from paloc.errors import ConfigError, PalocError
from paloc.eval.alignment import compute_alignment
from paloc.eval.ape import ape
from paloc.eval.kitti_drift import kitti_drift
from paloc.eval.options import TrajectoryEvalOptions
from paloc.eval.rpe import rpe
from paloc.eval.sync import AssociationError
from paloc.eval.time_offset import estimate_time_offset
from paloc.eval.trajectory_eval import evaluate_trajectories


def line(n: int = 11, step: float = 1.0, t0: float = 0.0, dt: float = 0.1) -> Trajectory:
    """Straight line along x, identity orientation."""
    t = t0 + np.arange(n) * dt
    pos = np.column_stack([np.arange(n) * step, np.zeros(n), np.zeros(n)])
    return Trajectory(t, pos, np.tile([0, 0, 0, 1.0], (n, 1)))


def curve(n: int = 300, dt: float = 0.1, t0: float = 50.0) -> Trajectory:
    t = t0 + np.arange(n) * dt
    a = 0.2 * (t - t0)
    pos = np.column_stack([8 * np.cos(a), 5 * np.sin(2 * a), 0.3 * (t - t0)])
    return Trajectory.from_rotations(t, pos, Rotation.from_euler("z", a[:, None]))


def test_constant_offset_ape_by_hand() -> None:
    ref = curve(n=11)
    est = Trajectory(ref.timestamps, ref.positions + [0.3, 0.4, 0.0], ref.quaternions)
    res = ape(ref, est)
    assert res.stats["rmse"] == pytest.approx(0.5) and res.stats["std"] == pytest.approx(0.0)
    assert res.stats["sse"] == pytest.approx(11 * 0.25)
    # the default alignment "none" keeps the error; se3 removes it
    ev = evaluate_trajectories(ref, est)
    assert ev.ape["translation"].stats["rmse"] == pytest.approx(0.5)
    assert ev.ape_axes["x"]["mean"] == pytest.approx(0.3)
    ev = evaluate_trajectories(ref, est, TrajectoryEvalOptions(align="se3"))
    assert ev.ape["translation"].stats["rmse"] == pytest.approx(0.0, abs=1e-9)
    np.testing.assert_allclose(ev.alignment.translation, [-0.3, -0.4, 0.0], atol=1e-9)
    assert ev.alignment.n_used == 11


def test_rotation_error_by_hand() -> None:
    ref = line()
    q = Rotation.from_euler("z", np.full((11, 1), 10.0), degrees=True).as_quat()
    est = Trajectory(ref.timestamps, ref.positions, q)
    assert ape(ref, est, "rotation_angle_deg").stats["max"] == pytest.approx(10.0)
    # ‖R−I‖_F for a rotation by θ is 2·sqrt(1−cos θ)·... = sqrt(2)·2 sin(θ/2)
    expected = np.sqrt(2) * 2 * np.sin(np.deg2rad(5.0))
    assert ape(ref, est, "rotation_part").stats["mean"] == pytest.approx(expected)
    assert ape(ref, est, "full").stats["mean"] == pytest.approx(expected)  # translation 0


def test_rpe_scale_drift_by_hand() -> None:
    """Estimate steps 1.1 m where the reference steps 1 m: RPE per frame is 0.1 m."""
    ref = line()
    est = Trajectory(ref.timestamps, ref.positions * 1.1, ref.quaternions)
    r1 = rpe(ref, est, "translation", 1, "f")
    np.testing.assert_allclose(r1.error, 0.1, atol=1e-12)
    assert len(r1.error) == 10
    r5 = rpe(ref, est, "translation", 5, "f")
    np.testing.assert_allclose(r5.error, 0.5, atol=1e-12)
    assert r5.pairs.tolist() == [[0, 5], [5, 10]]
    # 2 m on the estimate (1.1 m steps) closes after 2 steps: pairs (0,2), (2,4), ...
    rm = rpe(ref, est, "translation", 2.0, "m")
    assert rm.pairs[:3].tolist() == [[0, 2], [2, 4], [4, 6]]
    rr = rpe(ref, est, "translation", 2.0, "m", pairs_from_reference=True)
    assert rr.pairs[:3].tolist() == [[0, 2], [2, 4], [4, 6]]
    ra = rpe(ref, est, "translation", 3.0, "m", all_pairs=True, pairs_from_reference=True)
    assert ra.pairs[:2].tolist() == [[0, 3], [1, 4]] and len(ra.pairs) == 8


def test_kitti_drift_scale_error() -> None:
    """A 1 % scale error is 1 % translational drift at every length, 0 deg/m rotation."""
    n = 1001
    ref = line(n=n)  # 1000 m
    est = Trajectory(ref.timestamps, ref.positions * 1.01, ref.quaternions)
    d = kitti_drift(ref, est)
    assert d["available"]
    # a sub-path ends at the first pose *beyond* L (KITTI devkit): L + 1 m here, divided by L
    per = d["per_length"]
    expected = sum(v["n"] * (float(L) + 1) / float(L) for L, v in per.items()) / sum(
        v["n"] for v in per.values()
    )
    assert d["translation_pct"] == pytest.approx(expected)
    assert per["100"]["translation_pct"] == pytest.approx(1.01)
    assert d["rotation_deg_per_m"] == pytest.approx(0.0, abs=1e-12)
    # 100 m from frame 0 ends at the first pose beyond 100 m: frame 101
    assert d["per_length"]["800"]["n"] == len(range(0, n - 801, 10))
    short = kitti_drift(line(n=20), line(n=20))
    assert not short["available"] and "shorter" in short["reason"]


def test_time_offset_recovered() -> None:
    ref = curve()
    true = 0.137
    rng = np.random.default_rng(0)
    # estimate clock runs 0.137 s behind: est stamp + 0.137 = ref stamp of the same pose
    t_est = np.arange(50.5, 78.0, 0.05)
    pos = np.column_stack(
        [np.interp(t_est + true, ref.timestamps, ref.positions[:, k]) for k in range(3)]
    ) + rng.normal(0, 0.005, (len(t_est), 3))
    est = Trajectory(t_est, pos, np.tile([0, 0, 0, 1.0], (len(t_est), 1)))
    off = estimate_time_offset(ref, est, "none", search_s=1.0)
    assert off.offset == pytest.approx(true, abs=3e-3)
    ev = evaluate_trajectories(ref, est, TrajectoryEvalOptions(t_offset="auto", t_max_diff=0.03))
    assert ev.offset_estimate is not None and ev.association.offset == off.offset
    ev0 = evaluate_trajectories(ref, est, TrajectoryEvalOptions(t_max_diff=0.03))
    assert ev.ape["translation"].stats["rmse"] < 0.5 * ev0.ape["translation"].stats["rmse"]


def test_no_overlap_error_states_counts_and_spans() -> None:
    ref = line(n=1200, dt=0.1, t0=0.0)
    est = line(n=50, dt=0.1, t0=500.0)
    with pytest.raises(AssociationError) as info:
        evaluate_trajectories(ref, est)
    msg = str(info.value)
    assert "matched 0 of 50 poses with max_diff 0.01 s" in msg
    assert "reference spans [0.000000, 119.900000] s (1200 poses)" in msg
    assert "estimate spans [500.000000, 504.900000] s (50 poses)" in msg


def test_too_few_matches_for_alignment() -> None:
    ref = line(n=100)
    est = line(n=2, t0=ref.timestamps[5])
    with pytest.raises(AssociationError, match=r"matched 2 of 2 poses .*\(need at least 3\)"):
        evaluate_trajectories(ref, est, TrajectoryEvalOptions(align="se3"))
    with pytest.raises(PalocError, match="needs at least 3 matched poses, got 2"):
        compute_alignment(ref.subset(np.arange(10)), ref.subset(np.arange(10)), "sim3", 2)
    with pytest.raises(PalocError, match="collinear"):
        compute_alignment(ref, ref, "se3")  # a straight line fixes no rotation about it


def test_bad_options() -> None:
    ref = curve()
    with pytest.raises(ConfigError, match="align"):
        evaluate_trajectories(ref, ref, TrajectoryEvalOptions(align="posyaw"))
    with pytest.raises(ConfigError, match="rpe_delta"):
        evaluate_trajectories(ref, ref, TrajectoryEvalOptions(rpe_deltas=(1.5,)))
    with pytest.raises(ConfigError, match="t_offset"):
        evaluate_trajectories(ref, ref, TrajectoryEvalOptions(t_offset="later"))
    with pytest.raises(PalocError, match="no pose pairs"):
        evaluate_trajectories(ref, ref, TrajectoryEvalOptions(rpe_deltas=(1e4,), rpe_unit="m"))


def test_origin_alignment_by_hand() -> None:
    ref = curve()
    T = np.eye(4)
    T[:3, :3] = Rotation.from_euler("xyz", [0.1, -0.2, 1.0]).as_matrix()
    T[:3, 3] = [3, 4, 5]
    est = ref.transformed(T)
    al = compute_alignment(ref, est, "origin")
    np.testing.assert_allclose(al.matrix, np.linalg.inv(T), atol=1e-12)
    assert ape(ref, al.apply(est)).stats["max"] == pytest.approx(0.0, abs=1e-9)


def test_kitti_frame_index_hint() -> None:
    ref = curve(t0=1.7e9)
    est = Trajectory(np.arange(len(ref), dtype=float), ref.positions, ref.quaternions)
    with pytest.raises(AssociationError, match=r"estimate stamps are 0, 1, 2, ... \(KITTI"):
        evaluate_trajectories(ref, est)
