"""DM on synthetic geometry: a long featureless corridor is flagged along its axis, a box room
is not, and the partial prior leaves the flagged direction to the other factors."""

import gtsam
import numpy as np
import pytest
from gtsam.symbol_shorthand import X

from paloc.engine.config import MapFactorConfig
from paloc.engine.map_factor import MapMatcher
from paloc.engine.prior_map import PriorMap
from paloc.engine.scan_cells import ScanCells


def _plane(rng, origin, u, v, nu, nv, step=0.1):
    a = rng.uniform(0, nu, size=int(nu * nv / step**2))
    b = rng.uniform(0, nv, size=a.size)
    return np.asarray(origin) + a[:, None] * np.asarray(u) + b[:, None] * np.asarray(v)


def corridor(rng, length=60.0, width=3.0, height=3.0):
    x0 = -length / 2
    return np.vstack(
        [
            _plane(rng, [x0, -width / 2, 0], [1, 0, 0], [0, 1, 0], length, width),
            _plane(rng, [x0, -width / 2, height], [1, 0, 0], [0, 1, 0], length, width),
            _plane(rng, [x0, -width / 2, 0], [1, 0, 0], [0, 0, 1], length, height),
            _plane(rng, [x0, width / 2, 0], [1, 0, 0], [0, 0, 1], length, height),
        ]
    )


def box_room(rng, size=(10.0, 8.0, 3.0)):
    sx, sy, sz = size
    o = np.array([-sx / 2, -sy / 2, 0])
    return np.vstack(
        [
            _plane(rng, o, [1, 0, 0], [0, 1, 0], sx, sy),
            _plane(rng, o + [0, 0, sz], [1, 0, 0], [0, 1, 0], sx, sy),
            _plane(rng, o, [1, 0, 0], [0, 0, 1], sx, sz),
            _plane(rng, o + [0, sy, 0], [1, 0, 0], [0, 0, 1], sx, sz),
            _plane(rng, o, [0, 1, 0], [0, 0, 1], sy, sz),
            _plane(rng, o + [sx, 0, 0], [0, 1, 0], [0, 0, 1], sy, sz),
        ]
    )


def _scan_from(map_pts, rng, T_true, radius=12.0, noise=0.01):
    """Body-frame points of the map within a radius of the sensor, with range noise."""
    near = map_pts[np.linalg.norm(map_pts - T_true[:3, 3], axis=1) < radius]
    near = near[rng.choice(len(near), size=min(len(near), 8000), replace=False)]
    body = (near - T_true[:3, 3]) @ T_true[:3, :3]
    return body + rng.normal(scale=noise, size=body.shape)


def _pose(x=0.0, y=0.0, z=1.5, yaw=0.0):
    return gtsam.Pose3(gtsam.Rot3.Yaw(yaw), np.array([x, y, z])).matrix()


@pytest.fixture(scope="module")
def rng():
    return np.random.default_rng(7)


def _match(map_pts, rng, T_true, T_pred, **cfg):
    matcher = MapMatcher(PriorMap(map_pts, voxel=0.1), MapFactorConfig(scan_voxel=0.3, **cfg))
    return matcher.match(_scan_from(map_pts, rng, T_true), T_pred)


def test_corridor_flags_its_axis(rng):
    T_true = _pose(yaw=0.0)
    m = _match(corridor(rng), rng, T_true, _pose(x=0.3, y=0.05))
    assert m.mode == "partial"
    assert m.degeneracy.axis_flags == ["x"]
    assert m.degeneracy.ratios[0] < 0.1 < min(m.degeneracy.ratios[1:])
    # the well-constrained part is corrected: y and z back to the truth
    assert abs(m.T[1, 3] - T_true[1, 3]) < 0.02 and abs(m.T[2, 3] - T_true[2, 3]) < 0.02
    # along x the measurement keeps the prediction and carries (almost) no information
    assert abs(m.T[0, 3] - 0.3) < 1e-6
    sigma = np.sqrt(np.diag(np.linalg.inv(m.information)))
    assert sigma[3] > 100 * sigma[4]


def test_box_room_not_flagged(rng):
    T_true = _pose(x=1.0, y=-0.5, yaw=0.4)
    m = _match(box_room(rng), rng, T_true, _pose(x=1.2, y=-0.4, yaw=0.45))
    assert m.mode == "full", m.degeneracy
    assert m.degeneracy.axis_flags == []
    err = gtsam.Pose3.Logmap(gtsam.Pose3(np.linalg.inv(T_true) @ m.T))
    assert np.linalg.norm(err[3:]) < 0.02 and np.linalg.norm(err[:3]) < 0.005


def test_without_degeneracy_handling_full_prior(rng):
    m = _match(corridor(rng), rng, _pose(), _pose(x=0.3), degeneracy=False)
    assert m.mode == "full" and m.free_directions is None
    assert np.linalg.matrix_rank(m.information) == 6
    sigma = np.sqrt(np.diag(np.linalg.inv(m.information)))
    assert sigma[3] < 1.0  # x is claimed (wrongly), from the last tilts of its normals


def test_partial_prior_leaves_degenerate_direction_free(rng):
    """Graph: odometry says x = 2.0; the corridor map factor must not move x, but fixes y."""
    T_true = _pose(x=2.0)
    m = _match(corridor(rng), rng, T_true, _pose(x=2.4, y=0.2))
    graph = gtsam.NonlinearFactorGraph()
    odo = gtsam.noiseModel.Diagonal.Sigmas(np.array([0.05] * 3 + [0.5] * 3))
    graph.add(gtsam.PriorFactorPose3(X(0), gtsam.Pose3(_pose(x=2.4, y=0.2)), odo))
    graph.add(
        gtsam.PriorFactorPose3(
            X(0), gtsam.Pose3(m.T), gtsam.noiseModel.Gaussian.Information(m.information)
        )
    )
    init = gtsam.Values()
    init.insert(X(0), gtsam.Pose3(_pose(x=2.4, y=0.2)))
    est = gtsam.LevenbergMarquardtOptimizer(graph, init).optimize().atPose3(X(0))
    assert abs(est.x() - 2.4) < 0.01  # free along the corridor: odometry decides
    assert abs(est.y()) < 0.02  # map decides across it


def test_initialisation_refuses_a_featureless_corridor(rng):
    """Any position along the corridor fits a scan from its middle: refuse, do not guess."""
    from paloc.engine.config import InitConfig
    from paloc.engine.initialization import InitialisationError, initialise

    pts = corridor(rng)
    prior = PriorMap(pts, voxel=0.1)
    scan = _scan_from(pts, rng, _pose(x=3.0))
    with pytest.raises(InitialisationError, match="ambiguous|cannot fix"):
        initialise(prior, scan, InitConfig(), acc_body=np.array([0, 0, 9.81]))


def test_initialisation_finds_the_box_room_pose(rng):
    from paloc.engine.config import InitConfig
    from paloc.engine.initialization import initialise

    pts = box_room(rng)
    prior = PriorMap(pts, voxel=0.1)
    pts_in = np.vstack([pts, _plane(rng, [1.0, 1.0, 0.0], [1, 0, 0], [0, 0, 1], 3.0, 2.0)])
    T_true = _pose(x=-1.5, y=1.0, yaw=2.0)
    prior = PriorMap(pts_in, voxel=0.1)  # a low panel breaks the room's symmetry
    res = initialise(prior, _scan_from(pts_in, rng, T_true), InitConfig(), np.array([0, 0, 9.81]))
    assert np.linalg.norm(res.T[:3, 3] - T_true[:3, 3]) < 0.05
    assert res.method == "automatic" and res.fitness > 0.9


def test_voxel_counts_undo_the_boundary_bias():
    """A wall 1 cm behind a voxel boundary, 3 cm of range noise along its normal: the thin
    cells in front of the boundary hold one tail of the noise only. Equally weighted, the
    centroids put the wall 6 mm off; weighted by count they average to the points again."""
    rng = np.random.default_rng(1)
    n = 20000
    wall = np.c_[0.01 + rng.normal(0, 0.03, n), rng.uniform(0, 4, (n, 2))]
    cells = ScanCells.of(wall, 0.4)
    assert cells.counts.sum() == n
    w = cells.weights(np.arange(len(cells)), np.tile([1.0, 0, 0], (len(cells), 1)))
    assert abs(cells.points[:, 0].mean() - 0.01) > 0.004
    assert abs(w @ cells.points[:, 0] / w.sum() - 0.01) < 0.0005


def test_voxel_across_a_corner_loses_weight():
    """A voxel holding floor and wall points has a centroid on neither; matched to the floor
    normal its points spread 10 cm in height and it counts for a fraction of a flat voxel."""
    rng = np.random.default_rng(2)
    floor = np.c_[rng.uniform(0, 0.4, (200, 2)), rng.normal(0, 0.01, 200)]
    wall = np.c_[rng.uniform(0, 0.4, 100), np.full(100, 0.39), rng.uniform(0, 0.4, 100)]
    flat = floor + [1.0, 0, 0]  # a second voxel, floor only
    cells = ScanCells.of(np.vstack([floor, wall, flat[:300], flat[:0]]), 0.4)
    up = np.tile([0.0, 0, 1.0], (len(cells), 1))
    w = cells.weights(np.arange(len(cells)), up)
    corner = int(np.argmin(cells.points[:, 0]))
    assert w[corner] < 0.4 * w[1 - corner]


def test_prior_map_has_no_normals_at_corners():
    """Map points whose neighbourhood bends round a floor-wall edge carry no normal, so no
    point-to-plane residual is measured against a plane tilted halfway between the two."""
    rng = np.random.default_rng(3)
    prior = PriorMap(corridor(rng), voxel=0.1)
    p = prior.points
    edge = (np.abs(np.abs(p[:, 1]) - 1.5) < 0.04) & (p[:, 2] < 0.04)
    inside = (np.abs(np.abs(p[:, 1]) - 1.5) < 0.02) & (p[:, 2] > 0.5) & (p[:, 2] < 2.5)
    assert edge.sum() > 50 and inside.sum() > 1000
    assert prior.has_normal[edge].mean() < 0.3
    assert prior.has_normal[inside].mean() > 0.99


def test_registration_stays_where_it_started_along_the_free_axis():
    """Started 0.5 m off along a featureless corridor (and 10 cm across it), the registration
    fixes the lateral offset and leaves the free axis where it was: the body is yawed, so the
    free axis is not the body's x axis, and a slide along it would leak into y and z."""
    rng = np.random.default_rng(4)
    pts = corridor(rng)
    T_true = gtsam.Pose3(gtsam.Rot3.Ypr(0.3, 0.05, 0.02), np.array([0.0, 0.2, 1.5])).matrix()
    T_start = T_true.copy()
    T_start[:3, 3] += [0.5, 0.1, 0.0]
    matcher = MapMatcher(PriorMap(pts, voxel=0.1), MapFactorConfig(scan_voxel=0.3))
    scan = _scan_from(pts, rng, T_true, radius=20.0)
    T = matcher.register(ScanCells.of(scan, 0.3), T_start)[0]
    assert abs(T[0, 3] - T_start[0, 3]) < 0.02
    assert np.abs(T[1:3, 3] - T_true[1:3, 3]).max() < 0.005


def test_weak_information_keeps_only_what_is_measured_within_sigma():
    from paloc.engine.degeneracy import weak_information

    info = np.diag([1e6, 1e6, 1e6, 400.0, 1e4, 1e4])  # x: sigma 5 cm
    free = np.eye(6)[:, [3]]
    weak, kept = weak_information(info, free, sigma=0.1, char_length=3.0, inflation=1.5)
    assert kept.shape == (6, 1) and abs(abs(kept[3, 0]) - 1.0) < 1e-12
    assert np.isclose(weak[3, 3], 400.0 / 1.5**2)  # inflated, nothing but x
    assert np.allclose(np.delete(np.delete(weak, 3, 0), 3, 1), 0.0)
    # 5 cm x 1.5 is outside a 5 cm gate: stays free
    weak, kept = weak_information(info, free, sigma=0.05, char_length=3.0, inflation=1.5)
    assert kept.shape == (6, 0) and not weak.any()


def test_far_end_wall_keeps_the_flagged_axis_weakly():
    """A corridor whose end shows a small patch 10 m behind: too few points for the count test
    (x stays flagged), but they fix x to millimetres, so the factor keeps x, at the truth,
    with its sigma inflated, instead of leaving it at the 30 cm wrong prediction."""
    rng = np.random.default_rng(5)
    patch = _plane(rng, [-30.0, -0.3, 1.2], [0, 1, 0], [0, 0, 1], 0.6, 0.6)
    pts = np.vstack([corridor(rng), patch])
    T_true = _pose(x=-20.0)
    matcher = MapMatcher(PriorMap(pts, voxel=0.1), MapFactorConfig(scan_voxel=0.3))
    scan = _scan_from(pts, rng, T_true, radius=12.0)
    m = matcher.match(scan, _pose(x=-19.7, y=0.05))
    assert m.mode == "partial" and m.degeneracy.axis_flags == ["x"]
    assert abs(m.T[0, 3] - T_true[0, 3]) < 0.02
    sigma_x = np.sqrt(np.linalg.inv(m.information)[3, 3])
    assert 0.001 < sigma_x < MapFactorConfig().weak_sigma
    # the same scan with the weak directions switched off: x left at the prediction
    off = MapMatcher(matcher.map, MapFactorConfig(scan_voxel=0.3, weak_sigma=0.0))
    m_off = off.match(scan, _pose(x=-19.7, y=0.05))
    assert abs(m_off.T[0, 3] + 19.7) < 1e-6
    assert np.sqrt(np.linalg.inv(m_off.information)[3, 3]) > 1.0
