"""Map metrics on constructed cases whose answers follow from the definitions."""

from __future__ import annotations

import numpy as np
import pytest

from paloc.errors import PalocError
from paloc.eval.map_metrics import evaluate_maps, write_error_map
from paloc.eval.options import MapEvalOptions


def grid_plane(step: float = 0.02, size: float = 2.0) -> np.ndarray:
    u = np.arange(0.0, size, step)
    x, y = np.meshgrid(u, u)
    return np.column_stack([x.ravel(), y.ravel(), np.zeros(x.size)])


def by_tau(ev, tau: float) -> dict:
    return next(r for r in ev.per_threshold if r["tau_m"] == tau)


def test_identical_maps_are_perfect() -> None:
    p = grid_plane()
    ev = evaluate_maps(p, p.copy())
    for row in ev.per_threshold:
        assert row["ac_m"] == 0.0 and row["com"] == 1.0 and row["coverage"] == 1.0
        assert row["f_score"] == 1.0
    assert ev.chamfer == 0.0 and ev.n_corr == len(p)


def test_plane_shifted_along_normal() -> None:
    """Every est point is exactly 0.06 m off the plane: inside τ ≥ 0.08, outside τ ≤ 0.05."""
    ref = grid_plane()
    est = ref + [0.0, 0.0, 0.06]
    ev = evaluate_maps(ref, est)
    assert by_tau(ev, 0.08)["ac_m"] == pytest.approx(0.06, abs=1e-12)
    assert by_tau(ev, 0.08)["com"] == 1.0
    assert by_tau(ev, 0.05)["com"] == 0.0 and by_tau(ev, 0.05)["ac_m"] == 0.0
    assert ev.chamfer == pytest.approx(0.12, abs=1e-12)


def test_missing_region_lowers_coverage_not_accuracy() -> None:
    ref = grid_plane()
    est = ref[ref[:, 0] < 1.0]  # the estimate maps only half of the reference
    ev = evaluate_maps(ref, est)
    row = by_tau(ev, 0.05)
    assert row["ac_m"] == 0.0 and row["com"] == 1.0
    # grid columns x = 0, 0.02, ..., 1.98; the estimate ends at x = 0.98, so reference columns
    # up to x = 1.02 (0.04 away) are covered and x = 1.04 (0.06 away) is not: 52 of 100
    assert row["coverage"] == pytest.approx(0.52, abs=1e-12)
    assert row["f_score"] == pytest.approx(2 * 0.52 / 1.52)


def test_noise_gives_rms_of_normal_offsets() -> None:
    """z-noise σ = 0.01 on a dense plane: AC(0.2) ≈ σ (horizontal NN error is negligible)."""
    rng = np.random.default_rng(0)
    ref = grid_plane(step=0.005, size=1.0)
    est = grid_plane(step=0.005, size=1.0)[::3]
    est[:, 2] += rng.normal(0, 0.01, len(est))
    ev = evaluate_maps(ref, est)
    row = by_tau(ev, 0.2)
    assert row["com"] == 1.0
    assert row["ac_m"] == pytest.approx(np.sqrt(np.mean(est[:, 2] ** 2)), rel=0.02)


def test_outliers_count_in_completeness_and_correspondences() -> None:
    """Outliers 0.5 m off count as correspondences (≤ 1 m) but not as inliers of any τ;
    outliers 5 m off are not correspondences at all."""
    ref = grid_plane()
    n = len(ref)
    near = ref[:100] + [0, 0, 0.5]
    far = ref[:50] + [0, 0, 5.0]
    est = np.vstack([ref, near, far])
    ev = evaluate_maps(ref, est)
    assert ev.n_corr == n + 100
    row = by_tau(ev, 0.2)
    assert row["com"] == pytest.approx(n / (n + 150))
    assert row["ac_m"] == 0.0
    assert row["coverage"] == 1.0
    assert ev.d_est[-50:] == pytest.approx(np.full(50, 5.0))  # exact, beyond the NN bound
    assert ev.chamfer == pytest.approx((100 * 0.5 + 50 * 5.0) / (n + 150))


def test_ac_denominator_is_all_correspondences() -> None:
    ref = grid_plane()
    est = np.vstack([ref + [0, 0, 0.05], ref + [0, 0, 0.15]])  # half at 5 cm, half at 15 cm
    ev = evaluate_maps(ref, est)
    # τ = 0.1: only the 5 cm half is inside, but N_corr counts both halves
    assert by_tau(ev, 0.1)["ac_m"] == pytest.approx(np.sqrt(0.05**2 / 2))
    assert by_tau(ev, 0.2)["ac_m"] == pytest.approx(np.sqrt((0.05**2 + 0.15**2) / 2))


def test_icp_recovers_a_known_offset() -> None:
    rng = np.random.default_rng(1)
    # three orthogonal planes constrain all 6 DoF
    p = grid_plane(step=0.04)
    ref = np.vstack([p, p[:, [2, 0, 1]], p[:, [1, 2, 0]]]) + rng.normal(0, 1e-3, (3 * len(p), 3))
    est = ref + [0.05, -0.03, 0.04]
    ev = evaluate_maps(ref, est, MapEvalOptions(icp=True, icp_voxel=0.05))
    np.testing.assert_allclose(ev.transform[:3, 3], [-0.05, 0.03, -0.04], atol=5e-3)
    assert by_tau(ev, 0.05)["com"] > 0.95
    assert ev.icp["converged"] and ev.icp["accepted"]


def test_voxel_option_reduces_points() -> None:
    ref = grid_plane(step=0.01)
    ev = evaluate_maps(ref, ref.copy(), MapEvalOptions(voxel=0.05))
    assert ev.n_ref < len(ref) / 10 and ev.n_est == ev.n_ref


def test_bad_input_is_reported() -> None:
    p = grid_plane()
    with pytest.raises(PalocError, match="not finite"):
        evaluate_maps(p, np.vstack([p, [[np.nan, 0, 0]]]))
    with pytest.raises(PalocError, match="no points"):
        evaluate_maps(p, np.zeros((0, 3)))
    with pytest.raises(PalocError, match="thresholds"):
        evaluate_maps(p, p, MapEvalOptions(thresholds=(0.1, -1.0)))


def test_error_map_written(tmp_path) -> None:
    import open3d as o3d

    ref = grid_plane()
    ev = evaluate_maps(ref, ref + [0, 0, 0.1])
    out = tmp_path / "err.ply"
    write_error_map(str(out), ev.est_aligned, ev.d_est, 0.2)
    cloud = o3d.io.read_point_cloud(str(out))
    assert len(cloud.points) == len(ref)
    np.testing.assert_allclose(np.asarray(cloud.colors)[0], np.asarray(cloud.colors)[-1])


def test_icp_on_a_single_plane_is_rejected_not_applied() -> None:
    """A plane leaves in-plane motion free; outliers then drag GICP off. The guard keeps the
    initial transform and says why."""
    rng = np.random.default_rng(0)
    ref = grid_plane(step=0.01, size=4.0)
    est = ref + rng.normal(0, 0.03, ref.shape)
    est[:5000] += 0.5
    ev = evaluate_maps(ref, est, MapEvalOptions(icp=True))
    assert not ev.icp["accepted"] and ev.icp["rejected_because"]
    np.testing.assert_array_equal(ev.transform, np.eye(4))
    assert by_tau(ev, 0.2)["com"] >= 1 - 5000 / len(est) - 0.01


@pytest.mark.parametrize("fmt", ["pcd", "ply"])
def test_georeferenced_maps_score_as_local_ones(tmp_path, fmt: str) -> None:
    """The ICP case shifted into UTM coordinates: the same metrics, the same transform in the
    maps' frame, and an error map that keeps the coordinates to the millimetre."""
    from paloc.io.map_loader import load_map

    rng = np.random.default_rng(1)
    p = grid_plane(step=0.04)
    ref = np.vstack([p, p[:, [2, 0, 1]], p[:, [1, 2, 0]]]) + rng.normal(0, 1e-3, (3 * len(p), 3))
    est = ref + [0.05, -0.03, 0.04]
    opts = MapEvalOptions(icp=True, icp_voxel=0.05)
    local = evaluate_maps(ref, est, opts)
    shift = np.array([634_000.0, 5_185_000.0, 300.0])
    geo = evaluate_maps(ref + shift, est + shift, opts)
    for a, b in zip(local.per_threshold, geo.per_threshold, strict=True):
        assert a["com"] == b["com"] and a["ac_m"] == pytest.approx(b["ac_m"], abs=1e-6)
    R, t = geo.transform[:3, :3], geo.transform[:3, 3]
    np.testing.assert_allclose(R, local.transform[:3, :3], atol=1e-9)
    np.testing.assert_allclose(t + R @ shift - shift, local.transform[:3, 3], atol=1e-6)
    np.testing.assert_allclose(geo.est_aligned - shift, local.est_aligned, atol=1e-6)
    out = tmp_path / f"err.{fmt}"
    write_error_map(str(out), geo.est_aligned, geo.d_est, 0.2)
    np.testing.assert_allclose(load_map(out).points, geo.est_aligned, atol=1e-6, rtol=0)
