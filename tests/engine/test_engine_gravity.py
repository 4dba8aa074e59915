"""NG factor: analytic Jacobians against central differences, and that it levels a pose."""

import gtsam
import numpy as np
from gtsam.symbol_shorthand import G, X

from paloc.engine.gravity_factor import gravity_error, make_gravity_factor


def _numeric(acc, pose, g, eps=1e-6):
    Hp = np.zeros((4, 6))
    for i in range(6):
        d = np.zeros(6)
        d[i] = eps
        ep = gravity_error(acc, pose.retract(d), g)[0]
        em = gravity_error(acc, pose.retract(-d), g)[0]
        Hp[:, i] = (ep - em) / (2 * eps)
    Hg = np.zeros((4, 3))
    for i in range(3):
        d = np.zeros(3)
        d[i] = eps
        Hg[:, i] = (gravity_error(acc, pose, g + d)[0] - gravity_error(acc, pose, g - d)[0]) / (
            2 * eps
        )
    return Hp, Hg


def test_jacobians_match_numerical():
    rng = np.random.default_rng(3)
    for _ in range(20):
        pose = gtsam.Pose3(gtsam.Rot3.Expmap(rng.normal(size=3)), rng.normal(size=3))
        acc = rng.normal(size=3) * 5
        g = rng.normal(size=3)
        _, Hp, Hg = gravity_error(acc, pose, g, want_jacobians=True)
        Np, Ng = _numeric(acc, pose, g)
        np.testing.assert_allclose(Hp, Np, atol=1e-6)
        np.testing.assert_allclose(Hg, Ng, atol=1e-6)
        assert np.all(Hp[:, 3:] == 0)  # translation does not enter


def test_custom_factor_linearisation_matches():
    pose = gtsam.Pose3(gtsam.Rot3.Ypr(0.3, 0.1, -0.2), np.array([1.0, 2.0, 3.0]))
    values = gtsam.Values()
    values.insert(X(0), pose)
    values.insert(G(0), np.array([0.05, -0.02, -0.98]))
    factor = make_gravity_factor(X(0), G(0), np.array([0.4, -0.3, 9.7]), sigma=1.0)
    A, _ = factor.linearize(values).jacobian()
    _, Hp, Hg = gravity_error(np.array([0.4, -0.3, 9.7]), pose, values.atPoint3(G(0)), True)
    np.testing.assert_allclose(A, np.hstack([Hp, Hg]), atol=1e-9)


def test_levels_a_tilted_pose():
    """A still IMU reading (0,0,9.81) with a tilted initial pose: NG pulls roll/pitch to 0."""
    graph = gtsam.NonlinearFactorGraph()
    graph.add(
        gtsam.PriorFactorPoint3(
            G(0), np.array([0, 0, -1.0]), gtsam.noiseModel.Isotropic.Sigma(3, 1e-3)
        )
    )
    weak = gtsam.noiseModel.Diagonal.Sigmas(np.array([1.0, 1.0, 1.0, 1e-3, 1e-3, 1e-3]))
    graph.add(
        gtsam.PriorFactorPose3(X(0), gtsam.Pose3(gtsam.Rot3.Ypr(0.5, 0.1, 0.1), np.zeros(3)), weak)
    )
    graph.add(make_gravity_factor(X(0), G(0), np.array([0, 0, 9.81]), sigma=1e-3))
    init = gtsam.Values()
    init.insert(X(0), gtsam.Pose3(gtsam.Rot3.Ypr(0.5, 0.1, 0.1), np.zeros(3)))
    init.insert(G(0), np.array([0, 0, -1.0]))
    result = gtsam.LevenbergMarquardtOptimizer(graph, init).optimize()
    ypr = result.atPose3(X(0)).rotation().ypr()
    assert abs(ypr[1]) < 1e-3 and abs(ypr[2]) < 1e-3
    assert abs(ypr[0] - 0.5) < 0.02  # yaw barely moves: NG does not see it
