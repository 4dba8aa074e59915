"""Automatic initialisation on synthetic maps: the searches and tests that decide a start.

A corridor start whose only along-axis structure is an end wall beyond the probe range is found
(the slide along the weak direction, and the pull test instead of the per-frame count ratio);
without that wall the same start is refused. Floors are found per cell (two storeys, a narrow
passage), and the occupancy pre-filter never misses a point within its tolerance.
"""

import numpy as np
import pytest

from paloc.engine.config import InitConfig, MapFactorConfig
from paloc.engine.initialization import (
    DegenerateStartError,
    InitialisationError,
    initialise,
    relocalise,
)
from paloc.engine.map_factor import MapMatcher
from paloc.engine.map_occupancy import Occupancy
from paloc.engine.pose_verifier import degenerate_axes
from paloc.engine.prior_map import PriorMap
from paloc.engine.start_search import floor_cells


def _plane(rng, origin, u, v, nu, nv, step=0.1):
    a = rng.uniform(0, nu, size=int(nu * nv / step**2))
    b = rng.uniform(0, nv, size=a.size)
    return np.asarray(origin) + a[:, None] * np.asarray(u) + b[:, None] * np.asarray(v)


def _corridor(rng, end_wall: bool, length=60.0, width=3.0, height=3.0):
    x0 = -length / 2
    parts = [
        _plane(rng, [x0, -width / 2, 0], [1, 0, 0], [0, 1, 0], length, width),
        _plane(rng, [x0, -width / 2, height], [1, 0, 0], [0, 1, 0], length, width),
        _plane(rng, [x0, -width / 2, 0], [1, 0, 0], [0, 0, 1], length, height),
        _plane(rng, [x0, width / 2, 0], [1, 0, 0], [0, 0, 1], length, height),
    ]
    if end_wall:
        parts.append(_plane(rng, [-x0, -width / 2, 0], [0, 1, 0], [0, 0, 1], width, height))
    return np.vstack(parts)


def _scan_from(map_pts, rng, T_true, radius, noise=0.01):
    near = map_pts[np.linalg.norm(map_pts - T_true[:3, 3], axis=1) < radius]
    near = near[rng.choice(len(near), size=min(len(near), 20000), replace=False)]
    body = (near - T_true[:3, 3]) @ T_true[:3, :3]
    return body + rng.normal(scale=noise, size=body.shape)


def _pose(x=0.0, y=0.0, z=1.5, yaw=0.0):
    T = np.eye(4)
    T[:3, :3] = [[np.cos(yaw), -np.sin(yaw), 0], [np.sin(yaw), np.cos(yaw), 0], [0, 0, 1]]
    T[:3, 3] = [x, y, z]
    return T


UP = np.array([0.0, 0.0, 9.81])


def test_corridor_start_fixed_only_by_a_far_end_wall_is_found():
    """The end wall is 18 m ahead (beyond the 15 m probe range) and a few % of the scan
    (s_x < 0.03, what the per-frame count test flagged at its former threshold); the search
    must still find the start, not a slid one."""
    rng = np.random.default_rng(3)
    pts = _corridor(rng, end_wall=True)
    prior = PriorMap(pts, voxel=0.1)
    T_true = _pose(x=12.0, y=0.3, yaw=0.4)
    scan = _scan_from(pts, rng, T_true, radius=25.0)
    m = MapMatcher(prior, MapFactorConfig(scan_voxel=0.25)).match(scan, T_true)
    assert m.degeneracy.ratios[0] < 0.03
    res = initialise(prior, scan, InitConfig(), UP)
    assert np.linalg.norm(res.T[:3, 3] - T_true[:3, 3]) < 0.05
    assert res.degenerate_axes == ""


def test_same_start_without_the_end_wall_is_refused():
    rng = np.random.default_rng(3)
    pts = _corridor(rng, end_wall=False)
    prior = PriorMap(pts, voxel=0.1)
    T_true = _pose(x=12.0, y=0.3, yaw=0.4)
    with pytest.raises(InitialisationError, match="ambiguous|cannot fix"):
        initialise(prior, _scan_from(pts, rng, T_true, radius=25.0), InitConfig(), UP)


def _yaw(T):
    return float(np.arctan2(T[1, 0], T[0, 0]))


def _yaw_close(T, yaw, tol):
    return abs(np.angle(np.exp(1j * (_yaw(T) - yaw)))) < tol


def test_degenerate_start_names_each_family_of_equal_fits():
    """A start in the middle of a featureless corridor: every place along it fits, and so does
    the mirror pose (turned by 180 degrees, on the other side of the axis). The error hands
    over one candidate per family and the free direction, for a later scan to decide."""
    rng = np.random.default_rng(3)
    pts = _corridor(rng, end_wall=False)
    prior = PriorMap(pts, voxel=0.1)
    T_true = _pose(x=12.0, y=0.3, yaw=0.4)
    with pytest.raises(DegenerateStartError) as info:
        initialise(prior, _scan_from(pts, rng, T_true, radius=25.0), InitConfig(), UP)
    err = info.value
    assert len(err.directions) == 1 and abs(err.directions[0][0]) > 0.99
    assert 1 <= len(err.candidates) <= 4
    kinds = set()
    for C in err.candidates:  # right up to a slide along x: either the true side or the mirror
        same = abs(C[1, 3] - 0.3) < 0.05 and _yaw_close(C, 0.4, 0.02)
        mirror = abs(C[1, 3] + 0.3) < 0.05 and _yaw_close(C, 0.4 + np.pi, 0.02)
        assert (same or mirror) and abs(C[2, 3] - 1.5) < 0.05
        kinds.add("same" if same else "mirror")
    assert kinds == {"same", "mirror"}


def test_relocalise_finds_the_slide_once_the_end_wall_is_in_view():
    """Tracked from a wrong candidate (5 m off along the corridor, or the mirror family), a
    scan 6 m before the end wall is placed exactly; one from the middle is not placed at all."""
    rng = np.random.default_rng(8)
    pts = _corridor(rng, end_wall=True)
    prior = PriorMap(pts, voxel=0.1)
    x_axis = np.array([1.0, 0.0, 0.0])
    T_true = _pose(x=24.0, y=0.3, yaw=0.2)
    scan = _scan_from(pts, rng, T_true, radius=12.0)
    T_est = T_true.copy()
    T_est[0, 3] -= 5.0
    mirror = _pose(x=T_est[0, 3], y=-0.3, yaw=0.2 + np.pi)
    found = relocalise(prior, scan, [(mirror, [-x_axis]), (T_est, [x_axis])], InitConfig())
    assert found is not None and found.method == "deferred"
    assert np.linalg.norm(found.T[:3, 3] - T_true[:3, 3]) < 0.05
    assert _yaw_close(found.T, 0.2, 0.01)
    T_mid = _pose(x=0.0, y=0.3, yaw=0.2)
    mid_scan = _scan_from(pts, rng, T_mid, radius=12.0)
    assert relocalise(prior, mid_scan, [(T_mid, [x_axis])], InitConfig()) is None


def test_degenerate_axes_of_a_given_pose_in_the_corridor():
    """The pull test: shifted along the corridor nothing pulls the pose back; across it does."""
    rng = np.random.default_rng(4)
    pts = _corridor(rng, end_wall=False)
    prior = PriorMap(pts, voxel=0.1)
    T = _pose(x=0.0, y=0.2)
    assert degenerate_axes(prior, _scan_from(pts, rng, T, radius=12.0), T) == "x"


def test_floors_per_cell_cover_two_storeys_and_a_narrow_passage():
    rng = np.random.default_rng(5)
    ground = _plane(rng, [0, 0, 0], [1, 0, 0], [0, 1, 0], 10, 10)
    upper = _plane(rng, [0, 0, 3.0], [1, 0, 0], [0, 1, 0], 10, 4)  # second storey over y < 4
    passage = _plane(rng, [20, 0.3, 0.5], [1, 0, 0], [0, 1, 0], 6, 1.2)  # 1.2 m wide, raised
    prior = PriorMap(np.vstack([ground, upper, passage]), voxel=0.1)
    floors = floor_cells(prior, 2.0)
    in_room = floors[(floors[:, 0] < 10) & (floors[:, 1] < 4)]
    assert set(np.round(in_room[:, 2]).astype(int)) == {0, 3}
    in_passage = floors[floors[:, 0] > 19]
    assert len(in_passage) >= 3
    assert np.all(np.abs(in_passage[:, 1] - 0.9) < 0.35) and np.allclose(in_passage[:, 2], 0.5)


def test_occupancy_never_misses_a_point_within_its_voxel():
    rng = np.random.default_rng(6)
    pts = rng.uniform(-20, 20, (5000, 3))
    dense, keys = Occupancy(pts, 0.5), Occupancy(pts, 0.5, max_cells=10)
    assert dense.grid is not None and keys.keys is not None
    q = pts[rng.integers(0, len(pts), 20000)] + rng.uniform(-0.49, 0.49, (20000, 3))
    assert dense.hits(q).all() and keys.hits(q).all()
    far = rng.uniform(-60, 60, (20000, 3))
    assert np.array_equal(dense.hits(far), keys.hits(far))


def test_a_given_start_is_kept_along_the_axes_the_scan_cannot_fix():
    """The refinement moved a given passage start 5 cm along the free body x (and 1 cm
    across): x goes back to the given value and is held there by the first-pose prior; the
    lateral correction, which the map measures, is kept."""
    import gtsam

    from paloc.engine.config import EngineConfig
    from paloc.engine.initialization import InitResult
    from paloc.engine.start import keep_given

    given = gtsam.Pose3(gtsam.Rot3.Yaw(0.5), np.array([10.0, 2.0, 1.0])).matrix()
    refined = given @ gtsam.Pose3(gtsam.Rot3(), np.array([0.05, 0.01, 0.0])).matrix()
    init = InitResult(refined, "given", 0.9, 0.02, 1, 1, None, degenerate_axes="x")
    cfg = EngineConfig()
    T, cov = keep_given(init, given, cfg)
    body = T[:3, :3].T @ (T[:3, 3] - given[:3, 3])
    assert abs(body[0]) < 1e-9 and abs(body[1] - 0.01) < 1e-9
    assert np.allclose(T[:3, :3], refined[:3, :3])
    assert np.isclose(cov[3, 3], cfg.init.given_free_sigma**2)
    assert np.isclose(cov[4, 4], cfg.graph.prior_sigma_trans**2)


def test_a_map_of_scattered_points_has_no_floor_and_says_so():
    """Random points: no cell holds a floor, and the search refuses in one line (an empty
    floor list used to raise an IndexError)."""
    rng = np.random.default_rng(0)
    prior = PriorMap(rng.uniform(-10, 10, (20_000, 3)), 0.1)
    assert floor_cells(prior, 2.0).shape == (0, 3)
    scan = rng.uniform(-5, 5, (2000, 3))
    with pytest.raises(InitialisationError, match="no floor-like surface"):
        initialise(prior, scan, InitConfig(), np.array([0, 0, 9.81]))


class _AlignsAway:
    """A verifier whose quick alignment drags every start to one wrong place, where the probe
    fits best and the full refinement fits badly; refined as they were, the starts near the
    origin fit."""

    def __init__(self, wrong: np.ndarray):
        self.wrong = wrong
        self.refined: list[tuple] = []

    def register(self, pts, T, gate):
        T_a = T.copy()
        T_a[:3, 3] = self.wrong
        return T_a

    def fit(self, pts, T):
        return (0.9 if np.allclose(T[:3, 3], self.wrong) else 0.2), 0.05

    def refine(self, scan, T, skip_below=0.0):
        self.refined.append(tuple(T[:3, 3]))
        fits = np.linalg.norm(T[:3, 3] - [0.0, 0.0, 1.0]) < 0.5
        return T, (0.95 if fits else 0.3), 0.05


def test_stage_c_falls_back_to_the_pre_score_ranking_when_no_aligned_start_fits():
    from paloc.engine.initialization import _aligned, _refined

    cfg = InitConfig(max_hypotheses_refined=4)
    starts = [np.eye(4) for _ in range(20)]
    for i, T in enumerate(starts):
        T[:3, 3] = [float(i), 0.0, 1.0]
    wrong = np.array([50.0, 50.0, 1.0])
    ver = _AlignsAway(wrong)
    aligned = _aligned(ver, np.zeros((32, 3)), starts, cfg)
    assert [tuple(T[:3, 3]) for T in aligned] == [tuple(wrong)] * 4
    results = _refined(ver, None, starts, aligned, cfg, cfg.confirm_margin)
    assert ver.refined[4:] == [(float(i), 0.0, 1.0) for i in range(4)]
    best = max(results, key=lambda r: r[1])
    assert best[1] == 0.95 and tuple(best[0][:3, 3]) == (0.0, 0.0, 1.0)

    # a start stage C found is judged against the aligned ranking alone
    ver = _AlignsAway(np.array([0.0, 0.0, 1.0]))
    aligned = _aligned(ver, np.zeros((32, 3)), starts, cfg)
    _refined(ver, None, starts, aligned, cfg, cfg.confirm_margin)
    assert len(ver.refined) == 4
