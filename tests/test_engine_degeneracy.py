"""DM on synthetic geometry: a long featureless corridor is flagged along its axis, a box room
is not, and the partial prior leaves the flagged direction to the other factors."""

import gtsam
import numpy as np
import pytest
from gtsam.symbol_shorthand import X

from paloc.engine.config import MapFactorConfig
from paloc.engine.map_factor import MapMatcher, PriorMap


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
    assert m.mode == "full"
    sigma = np.sqrt(np.diag(np.linalg.inv(m.information)))
    assert sigma[3] < 10 * sigma[4]  # x is pinned (wrongly) as tightly as y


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
