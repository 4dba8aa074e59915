"""The fixed-lag online solver: a bounded window, the same newest states as ISAM2 over the
whole history, and every state that left the window kept at its last estimate."""

from __future__ import annotations

import gtsam
import numpy as np
from gtsam.symbol_shorthand import X

from paloc.engine.online_solver import OnlineSolver, solve_fresh

RATE, FRAMES, LAG = 10.0, 300, 2.0


def _params() -> gtsam.ISAM2Params:
    params = gtsam.ISAM2Params()
    params.setRelinearizeThreshold(0.01)
    return params


def _frame(k: int, rng) -> tuple[gtsam.NonlinearFactorGraph, gtsam.Values]:
    """Pose k of a walk along x: an odometry step from k-1 and, every 5th frame, a noisy
    absolute measurement (the map factor's role)."""
    graph, values = gtsam.NonlinearFactorGraph(), gtsam.Values()
    truth = gtsam.Pose3(gtsam.Rot3.Yaw(0.01 * k), np.array([0.1 * k, 0.0, 0.0]))
    noise = rng.normal(0.0, 0.02, 6)
    values.insert(X(k), truth.retract(noise))
    if k == 0 or k % 5 == 0:
        sigmas = gtsam.noiseModel.Diagonal.Sigmas(np.full(6, 0.05))
        graph.add(gtsam.PriorFactorPose3(X(k), truth.retract(noise / 4), sigmas))
    if k > 0:
        prev = gtsam.Pose3(gtsam.Rot3.Yaw(0.01 * (k - 1)), np.array([0.1 * (k - 1), 0.0, 0.0]))
        sigmas = gtsam.noiseModel.Diagonal.Sigmas(np.full(6, 0.01))
        graph.add(gtsam.BetweenFactorPose3(X(k - 1), X(k), prev.between(truth), sigmas))
    return graph, values


def test_the_window_stays_bounded_and_the_newest_state_is_isam2s():
    rng = np.random.default_rng(0)
    solver, isam = OnlineSolver(_params(), LAG), gtsam.ISAM2(_params())
    largest = 0
    for k in range(FRAMES):
        graph, values = _frame(k, rng)
        solver.update(graph, values, {X(k): k / RATE})
        isam.update(graph, values)
        largest = max(largest, len(solver.stamps))
        newest = solver.value(X(k), "Pose3")
        assert np.allclose(newest.matrix(), isam.calculateEstimatePose3(X(k)).matrix(), atol=2e-3)
    assert largest <= 2 * LAG * RATE + 1  # never more than twice the lag
    assert len(solver.stamps) < FRAMES / 4
    window = solver.window()
    for k in range(FRAMES):  # each state is in the window or frozen, never both
        assert window.exists(X(k)) != solver.frozen.exists(X(k))
    assert solver.frozen.size() + window.size() == FRAMES


def test_a_fresh_solve_keeps_every_state_it_solved():
    rng = np.random.default_rng(1)
    graph, values, stamps = gtsam.NonlinearFactorGraph(), gtsam.Values(), {}
    for k in range(100):
        g, v = _frame(k, rng)
        graph.push_back(g)
        values.insert(v)
        stamps[X(k)] = k / RATE
    solver, estimate = solve_fresh(_params(), LAG, graph, values, stamps)
    assert estimate.size() == 100
    assert max(solver.stamps.values()) - min(solver.stamps.values()) <= LAG
    isam = gtsam.ISAM2(_params())  # one solve over everything, as before the lag
    isam.update(graph, values)
    full = isam.calculateEstimate()
    for k in range(100):
        source = solver.frozen if solver.frozen.exists(X(k)) else estimate
        assert np.allclose(source.atPose3(X(k)).matrix(), full.atPose3(X(k)).matrix(), atol=1e-9)
    # the solver goes on from there, with a factor on a frozen state left to the batch pass
    g, v = _frame(100, rng)
    g.add(
        gtsam.PriorFactorPose3(X(0), estimate.atPose3(X(0)), gtsam.noiseModel.Isotropic.Sigma(6, 1))
    )
    solver.update(g, v, {X(100): 10.0})
    assert solver.exists(X(100)) and not solver.exists(X(0))
