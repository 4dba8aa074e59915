"""What the graph does when a solve fails numerically and stabilising alone does not help.

First the whole current segment is solved afresh from its last good estimate, after weak
priors on the variable gtsam named (``restart``); when that fails too, the segment is closed
before the newest frame and a new one starts there from its last good state under loose
priors (``new_segment``): the run goes on, and the frames around the failure are not
certified (``tracking``). The pieces (reading gtsam's message, the weak priors, the
finiteness check) are in ``solver_failures``.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import gtsam
import numpy as np
from gtsam.symbol_shorthand import B, V, X

from paloc.core.arrays import FloatArray
from paloc.engine.noise_models import diagonal
from paloc.engine.segments import Segment
from paloc.engine.solver_failures import describe, named_keys, stabilising_priors

if TYPE_CHECKING:
    from paloc.engine.graph import PalocGraph

RESTARTS = 3  # stabilised fresh solves of the segment before a new segment starts


def restart(g: PalocGraph, error: Exception) -> Exception | None:
    """A fresh ISAM2 over the whole segment and the new factors, from the last good
    estimate, after a weak prior on the variable the solver could not determine (or on
    the newest states); up to ``RESTARTS`` times. None when it solved, else the last
    error.

    A velocity or bias that only a missing or degenerate factor would have fixed makes
    the system indeterminate; a weak prior (1 m/s, the bias prior, 1 m / 1 rad) fixes it
    without moving a determined state measurably.
    """
    graph = gtsam.NonlinearFactorGraph(g.graph)
    graph.push_back(g.new_factors)
    for _ in range(RESTARTS):
        g.stats.count("solver_restart")
        for factor in _stabilising(g, str(error)):
            graph.add(factor)
            g.stats.count("stabilising_prior")
        try:
            g.online, estimate = g.solve(graph, g.values_for(graph))
        except RuntimeError as again:
            error = again
            continue
        g.graph, g.unsolved = graph, False
        g.online.set_whole(estimate)
        return None
    return error


def new_segment(g: PalocGraph, error: Exception, untrusted_for: float) -> None:
    """Close the current segment before the newest frame k and start a new one at k.

    The closed segment keeps what was solved (the graph before the failing update, its
    last good estimate). Frame k starts the new one from its best known state: its last
    good estimate, else the prediction it was added with; the velocity and bias of the
    newest solved frame. Priors hold them loosely: the pose by ``graph.recovery_sigma_*``
    grown by ``recovery_drift_*`` per second without a trusted registration (the drift
    of what the pose was predicted from), the velocity by ``recovery_sigma_vel``, the
    bias (a state of its own) by the bias prior. Frame k's own measurements (its map
    factor) go in with them, unless they fail again; if even the priors alone cannot be
    solved, the frame keeps those values and the next update solves the segment.
    """
    gc, k = g.cfg.graph, g.n - 1
    good = g.estimate
    T, v, b = _state_for_new_segment(g, k, good)
    own = {X(k), V(k)}
    kept = gtsam.NonlinearFactorGraph()
    for i in range(g.new_factors.size()):
        factor = g.new_factors.at(i)
        if factor is not None and set(factor.keys()) <= own:
            kept.add(factor)
    if k > g.segment_first:  # else the current segment is frame k alone: replaced
        closed = Segment(g.segment_first, g.graph, g.values_for(g.graph))
        g.segments.append(closed)
    g.segment_first = k
    g.has_gravity = False  # G(0) is the closed segment's; the next NG opens another
    values = gtsam.Values()
    values.insert(X(k), gtsam.Pose3(T))
    rot = gc.recovery_sigma_rot + gc.recovery_drift_rot * untrusted_for
    trans = gc.recovery_sigma_trans + gc.recovery_drift_trans * untrusted_for
    priors = gtsam.NonlinearFactorGraph()
    priors.add(gtsam.PriorFactorPose3(X(k), gtsam.Pose3(T), diagonal(rot, trans)))
    if g.use_imu:
        j = len(g.bias_starts)  # a bias state of the new segment's own
        g.bias_of[k] = j
        g.bias_starts.append(g.stamps[k])
        g.bias_last.append(g.stamps[k])
        assert v is not None and b is not None  # with the IMU, the state has both
        values.insert(V(k), v)
        values.insert(B(j), b)
        sigma = gtsam.noiseModel.Isotropic.Sigma(3, gc.recovery_sigma_vel)
        priors.add(gtsam.PriorFactorVector(V(k), v, sigma))
        priors.add(gtsam.PriorFactorConstantBias(B(j), b, g.bias_prior_noise()))
    for _ in range(priors.size()):
        g.stats.count("recovery_prior")
    g.stats.count("solver_recovery")
    g.initial = gtsam.Values(values)
    with_own = gtsam.NonlinearFactorGraph(priors)
    with_own.push_back(kept)
    solved = False
    for graph in (with_own, priors) if kept.size() else (priors,):
        try:
            g.online, estimate = g.solve(graph, values)
        except RuntimeError:
            continue
        g.graph, solved = graph, True
        g.online.set_whole(estimate)
        break
    if not solved:  # nothing solves: the frame keeps its prior values for now
        g.online, g.graph = g.new_session(), priors
        g.online.set_whole(gtsam.Values(values))
    g.unsolved = not solved
    g.recoveries.append({"frame": k, "t": g.stamps[k], "error": describe(error), "solved": solved})


def _state_for_new_segment(
    g: PalocGraph, k: int, good: gtsam.Values
) -> tuple[FloatArray, FloatArray | None, gtsam.imuBias.ConstantBias | None]:
    """Pose, velocity and bias a new segment at frame k starts from (finite)."""
    T = None
    for values in (good, g.initial):
        if values.exists(X(k)):
            T = values.atPose3(X(k)).matrix()
            break
    if T is None or not np.all(np.isfinite(T)):
        T = g.pose(k - 1) if k > 0 else np.eye(4)
    if not g.use_imu:
        return T, None, None
    if good.exists(V(k)):
        v = np.asarray(good.atVector(V(k)))
    elif k > 0:
        v = g.velocity(k - 1)
    else:
        v = np.zeros(3)
    key = B(g.bias_of[k])
    if good.exists(key):
        b = good.atConstantBias(key)
    else:
        b = g.bias(k - 1) if k > 0 else gtsam.imuBias.ConstantBias()
    if not np.all(np.isfinite(v)):
        v = np.zeros(3)
    if not np.all(np.isfinite(b.vector())):
        b = gtsam.imuBias.ConstantBias()
    return T, v, b


def _stabilising(g: PalocGraph, message: str) -> list[gtsam.NonlinearFactor]:
    """Weak priors on the variable named in the solver's message, else the newest states."""
    estimate = g.estimate
    keys = [k for k in named_keys(message) if estimate.exists(k) or g.initial.exists(k)]
    return stabilising_priors(keys or g.newest_keys(), estimate, g.initial, g.cfg.imu)
