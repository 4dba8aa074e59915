"""The online solver: ISAM2 over the states of the last ``graph.lag_seconds`` only.

ISAM2 over the whole history costs more with every frame, whatever its re-eliminations (its
relinearisation check and its bookkeeping touch every state): 0.7 ms a frame at the start of
a 90 s walk, 1.9 ms at its end, tens of ms after half an hour. Tracking only reads the newest
states, and a Gaussian marginal carries everything older exactly (up to its linearisation),
so gtsam's ``IncrementalFixedLagSmoother`` keeps the active set bounded: states older than
the lag are marginalised into a prior on the window. Each state leaving the window is frozen
at its last estimate; the batch pass at the end solves the whole graph from those, as before.

Marginalising re-eliminates the whole window (its ordering is constrained, and the prior it
leaves joins the oldest states to the shared ones: the bias, gravity): done every frame it
costs 6-8 ms, three times what ISAM2 costs after 900 frames. So the window grows to twice
the lag and then sheds its older half at once: one re-elimination per lag, and plain ISAM2
updates over at most twice the lag in between.
"""

from __future__ import annotations

import gtsam

from paloc.engine.solver_failures import check_finite, typed_value

NO_LAG = 1e12  # s: a fresh solve keeps every state until it has solved them


class OnlineSolver:
    """One fixed-lag session: its window's keys with their timestamps, and the states frozen
    when they left it. Keys of the window are read one at a time (``value``), as ISAM2's."""

    def __init__(self, params: gtsam.ISAM2Params, lag: float):
        self.lag = lag
        self.smoother = gtsam.IncrementalFixedLagSmoother(NO_LAG, params)
        self.stamps: dict[int, float] = {}  # keys in the window -> their timestamp
        self.frozen = gtsam.Values()  # states marginalised out, at their last estimate

    def exists(self, key: int) -> bool:
        return key in self.stamps

    def value(self, key: int, kind: str):
        """The window's estimate of one state (``kind``: Pose3, Vector, ConstantBias)."""
        return getattr(self.smoother, f"calculateEstimate{kind}")(key)

    def window(self) -> gtsam.Values:
        """The estimate of every state in the window (bounded: the lag's states)."""
        return self.smoother.calculateEstimate()

    def update(
        self, factors: gtsam.NonlinearFactorGraph, values: gtsam.Values, stamps: dict[int, float]
    ) -> None:
        """One update; ``stamps``: the new keys' timestamps and those of shared states to keep
        in the window (a bias, gravity). A factor on a state that has left the window is
        not the window's: it stays in the caller's whole graph for the batch pass only."""
        known = set(self.stamps) | set(stamps)
        inside = gtsam.NonlinearFactorGraph()
        for i in range(factors.size()):
            factor = factors.at(i)
            if factor is not None and set(factor.keys()) <= known:
                inside.add(factor)
        merged = {**self.stamps, **stamps}
        newest = max(merged.values())
        if newest - min(merged.values()) <= 2 * self.lag:
            self.smoother.update(inside, values, stamps)
            self.stamps = merged
            return
        oldest = newest - self.lag
        for key, stamp in merged.items():  # what leaves now keeps its last estimate
            if stamp < oldest:
                self.frozen.insert(key, self._last(key, values))
        self.smoother.setSmootherLag(self.lag)
        try:
            self.smoother.update(inside, values, stamps)
        finally:
            self.smoother.setSmootherLag(NO_LAG)
        self.stamps = {key: stamp for key, stamp in merged.items() if stamp >= oldest}

    def _last(self, key: int, values: gtsam.Values):
        return self._read(key) if key in self.stamps else typed_value(values, key)

    def _read(self, key: int):
        kind = {"x": "Pose3", "b": "ConstantBias"}.get(chr(gtsam.Symbol(key).chr()), "Vector")
        return self.value(key, kind)


def solve_fresh(
    params: gtsam.ISAM2Params,
    lag: float,
    graph: gtsam.NonlinearFactorGraph,
    values: gtsam.Values,
    stamps: dict[int, float],
) -> tuple[OnlineSolver, gtsam.Values]:
    """A new session over ``graph`` from ``values``: (session, estimate of every state).

    Every state is solved before the old ones leave the window (a restart over a whole
    segment solves it once, then keeps the lag). Raises on a numerical failure."""
    solver = OnlineSolver(params, NO_LAG)
    solver.update(graph, values, stamps)
    estimate = solver.window()
    check_finite(estimate, list(estimate.keys()))
    solver.lag = lag
    solver.update(gtsam.NonlinearFactorGraph(), gtsam.Values(), {})  # sheds what is old
    return solver, estimate
