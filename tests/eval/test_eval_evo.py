"""Cross-check of association, alignment, APE and RPE against evo 1.38.1 (the reference).

evo is used here only, never in paloc. Its ape()/rpe() mutate their inputs, hence deepcopy.
"""

from __future__ import annotations

import copy

import numpy as np
import pytest
from evo.core import metrics as evo_metrics
from evo.core import sync
from evo.core.trajectory import PoseTrajectory3D
from evo.main_ape import ape as evo_ape
from evo.main_rpe import rpe as evo_rpe

from helpers.evo import STATS, make_pair
from paloc.core.trajectory import Trajectory
from paloc.eval.alignment import compute_alignment
from paloc.eval.ape import ape
from paloc.eval.rpe import rpe
from paloc.eval.sync import associate

PR = evo_metrics.PoseRelation
Unit = evo_metrics.Unit
RELATIONS = {
    "translation": PR.translation_part,
    "rotation_angle_deg": PR.rotation_angle_deg,
    "rotation_angle_rad": PR.rotation_angle_rad,
    "rotation_part": PR.rotation_part,
    "full": PR.full_transformation,
}


def to_evo(traj: Trajectory) -> PoseTrajectory3D:
    return PoseTrajectory3D(
        positions_xyz=traj.positions.copy(),
        orientations_quat_wxyz=traj.quaternions_wxyz.copy(),
        timestamps=traj.timestamps.copy(),
    )


def assert_stats(ours: dict, theirs: dict) -> None:
    for key in STATS:
        assert ours[key] == pytest.approx(theirs[key], rel=1e-9, abs=1e-9), key


@pytest.mark.parametrize("seed", [0, 1])
@pytest.mark.parametrize("max_diff", [0.01, 0.05])
def test_association_matches_evo(seed: int, max_diff: float) -> None:
    ref, est = make_pair(seed)
    ours = associate(ref, est, max_diff=max_diff, offset=0.013)
    r, e = sync.associate_trajectories(to_evo(ref), to_evo(est), max_diff=max_diff, offset_2=0.013)
    assert ours.n_matched == r.num_poses > 10
    np.testing.assert_array_equal(ours.ref.timestamps, r.timestamps)
    np.testing.assert_array_equal(ours.est.timestamps, e.timestamps)


@pytest.mark.parametrize(
    "align,n_align",
    [("none", None), ("se3", None), ("sim3", None), ("origin", None), ("se3", 20), ("sim3", 50)],
)
@pytest.mark.parametrize("relation", list(RELATIONS))
def test_ape_matches_evo(align: str, n_align: int | None, relation: str) -> None:
    ref, est = make_pair(3)
    assoc = associate(ref, est, max_diff=0.03)
    al = compute_alignment(assoc.ref, assoc.est, align, n_align)
    ours = ape(assoc.ref, al.apply(assoc.est), relation)
    r, e = sync.associate_trajectories(to_evo(ref), to_evo(est), max_diff=0.03)
    res = evo_ape(
        copy.deepcopy(r),
        copy.deepcopy(e),
        RELATIONS[relation],
        align=align in ("se3", "sim3"),
        correct_scale=align == "sim3",
        n_to_align=n_align or -1,
        align_origin=align == "origin",
    )
    assert_stats(ours.stats, res.stats)
    np.testing.assert_allclose(ours.error, res.np_arrays["error_array"], rtol=1e-9, atol=1e-9)
    if align in ("se3", "sim3"):
        np.testing.assert_allclose(
            al.matrix, res.np_arrays["alignment_transformation_sim3"], atol=1e-9
        )


RPE_CASES = [(1, "f"), (7, "f"), (1.0, "m"), (4.0, "m")]


@pytest.mark.parametrize("delta,unit", RPE_CASES)
@pytest.mark.parametrize("all_pairs", [False, True])
@pytest.mark.parametrize("from_ref", [False, True])
@pytest.mark.parametrize("relation", ["translation", "rotation_angle_deg", "full"])
def test_rpe_matches_evo(
    delta: float, unit: str, all_pairs: bool, from_ref: bool, relation: str
) -> None:
    ref, est = make_pair(5)
    assoc = associate(ref, est, max_diff=0.03)
    al = compute_alignment(assoc.ref, assoc.est, "sim3")
    ours = rpe(assoc.ref, al.apply(assoc.est), relation, delta, unit, all_pairs, from_ref)
    r, e = sync.associate_trajectories(to_evo(ref), to_evo(est), max_diff=0.03)
    res = evo_rpe(
        copy.deepcopy(r),
        copy.deepcopy(e),
        RELATIONS[relation],
        delta=delta,
        delta_unit=Unit.frames if unit == "f" else Unit.meters,
        all_pairs=all_pairs,
        pairs_from_reference=from_ref,
        align=True,
        correct_scale=True,
    )
    assert len(ours.error) == len(res.np_arrays["error_array"]) > 5
    assert_stats(ours.stats, res.stats)
    np.testing.assert_allclose(ours.error, res.np_arrays["error_array"], rtol=1e-9, atol=1e-9)


def test_rpe_metres_on_stationary_stretches_matches_evo() -> None:
    """Repeated positions make runs of equal path distance: the all_pairs tie rule matters."""
    ref, est = make_pair(7, n=200)
    hold = np.repeat(np.arange(0, 200, 4), 4)[:200]
    ref = Trajectory(ref.timestamps, ref.positions[hold], ref.quaternions[hold])
    est_pos = np.column_stack(
        [np.interp(est.timestamps, ref.timestamps, ref.positions[:, k]) for k in range(3)]
    )
    est = Trajectory(est.timestamps, est_pos, est.quaternions)
    assoc = associate(ref, est, max_diff=0.05)
    for all_pairs in (False, True):
        ours = rpe(assoc.ref, assoc.est, "translation", 2.4, "m", all_pairs, True)
        r, e = sync.associate_trajectories(to_evo(ref), to_evo(est), max_diff=0.05)
        res = evo_rpe(
            copy.deepcopy(r),
            copy.deepcopy(e),
            PR.translation_part,
            delta=2.4,
            delta_unit=Unit.meters,
            all_pairs=all_pairs,
            pairs_from_reference=True,
        )
        assert len(ours.error) == len(res.np_arrays["error_array"]) > 5
        assert_stats(ours.stats, res.stats)


@pytest.mark.parametrize("align", ["none", "se3", "sim3", "origin"])
def test_full_pipeline_matches_evo(align: str) -> None:
    """evaluate_trajectories (offset, association, first-N alignment, APE, RPE in metres)
    against the same chain in evo."""
    from paloc.eval.options import TrajectoryEvalOptions
    from paloc.eval.trajectory_eval import evaluate_trajectories

    ref, est = make_pair(11)
    n_align = 40 if align in ("se3", "sim3") else None
    opts = TrajectoryEvalOptions(
        align=align,
        n_align=n_align,
        t_max_diff=0.02,
        t_offset=0.007,
        rpe_deltas=(2.0,),
        rpe_unit="m",
        rpe_all_pairs=True,
    )
    ev = evaluate_trajectories(ref, est, opts)
    r, e = sync.associate_trajectories(to_evo(ref), to_evo(est), max_diff=0.02, offset_2=0.007)
    kw = {
        "align": align in ("se3", "sim3"),
        "correct_scale": align == "sim3",
        "n_to_align": n_align or -1,
        "align_origin": align == "origin",
    }
    for rel, evo_rel in (
        ("translation", PR.translation_part),
        ("rotation_angle_deg", PR.rotation_angle_deg),
    ):
        res = evo_ape(copy.deepcopy(r), copy.deepcopy(e), evo_rel, **kw)
        assert_stats(ev.ape[rel].stats, res.stats)
        res = evo_rpe(
            copy.deepcopy(r),
            copy.deepcopy(e),
            evo_rel,
            delta=2.0,
            delta_unit=Unit.meters,
            all_pairs=True,
            **kw,
        )
        assert_stats(ev.rpe[rel][0].stats, res.stats)
    assert ev.association.n_matched == r.num_poses
    assert ev.alignment.n_used == (n_align or (1 if align == "origin" else 0))


@pytest.mark.parametrize("offset", [0.0, 0.011])
@pytest.mark.parametrize("denser", ["reference", "estimate"])
def test_interpolated_association_matches_evo(offset: float, denser: str) -> None:
    from evo.core.sync_method import SyncMethod

    ref, est = make_pair(13)
    if denser == "estimate":  # thin the reference so the estimate has more poses
        ref = ref.subset(np.arange(0, len(ref), 2))
        ref = Trajectory(ref.timestamps, ref.positions, ref.quaternions)
    ours = associate(ref, est, max_diff=0.05, offset=offset, method="interpolate")
    r, e = sync.associate_trajectories(
        to_evo(ref),
        to_evo(est),
        max_diff=0.05,
        offset_2=offset,
        sync_method=SyncMethod.interpolation,
    )
    assert (len(est) > len(ref)) == (denser == "estimate")
    np.testing.assert_allclose(ours.ref.timestamps, r.timestamps, rtol=0, atol=1e-9)
    np.testing.assert_allclose(ours.est.timestamps, e.timestamps, rtol=0, atol=1e-9)
    np.testing.assert_allclose(ours.ref.matrices(), np.array(r.poses_se3), atol=1e-9)
    np.testing.assert_allclose(ours.est.matrices(), np.array(e.poses_se3), atol=1e-9)
    res = evo_ape(copy.deepcopy(r), copy.deepcopy(e), PR.translation_part, align=True)
    al = compute_alignment(ours.ref, ours.est, "se3")
    assert_stats(ape(ours.ref, al.apply(ours.est)).stats, res.stats)
