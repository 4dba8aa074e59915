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

from typing import Any

import gtsam

from paloc.engine.solver_failures import check_finite, typed_value

NO_LAG = 1e12  # s: a fresh solve keeps every state until it has solved them
KEEP_EVERY = 50  # frames between window estimates kept for a restart
KINDS = {"x": "Pose3", "b": "ConstantBias"}  # the rest (velocity, gravity) are vectors


class OnlineSolver:
    """One fixed-lag session: its window's keys with their timestamps, the states frozen
    when they left it, and the estimate kept for a restart. Per frame only the newest states
    are read, one key at a time (``value``, ``read``): the whole estimate (``whole``) costs
    time in the number of frames, and is the same numbers bit for bit."""

    def __init__(self, params: gtsam.ISAM2Params, lag: float):
        self.lag = lag
        self.smoother = gtsam.IncrementalFixedLagSmoother(NO_LAG, params)
        self.stamps: dict[int, float] = {}  # keys in the window -> their timestamp
        self.frozen = gtsam.Values()  # states marginalised out, at their last estimate
        self.kept = gtsam.Values()  # the window's estimate at the last keep (or one set)
        self.stale = False  # the smoother holds a newer solution than ``kept``
        self.since_kept: list[gtsam.Values] = []  # each good update's newest states

    def exists(self, key: int) -> bool:
        return key in self.stamps

    def value(self, key: int, kind: str) -> Any:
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
            # gtsam's stub: its Mapping's key type (SupportsInt | SupportsIndex) is invariant
            self.smoother.update(inside, values, stamps)  # type: ignore[arg-type]
            self.stamps = merged
            return
        oldest = newest - self.lag
        for key, stamp in merged.items():  # what leaves now keeps its last estimate
            if stamp < oldest:
                self.frozen.insert(key, self._last(key, values))
        self.smoother.setSmootherLag(self.lag)
        try:
            # gtsam's stub: its Mapping's key type (SupportsInt | SupportsIndex) is invariant
            self.smoother.update(inside, values, stamps)  # type: ignore[arg-type]
        finally:
            self.smoother.setSmootherLag(NO_LAG)
        self.stamps = {key: stamp for key, stamp in merged.items() if stamp >= oldest}

    def newest(self, keys: list[int]) -> gtsam.Values:
        """These states' estimate, key by key (the newest frame's, for ``check_finite``)."""
        values = gtsam.Values()
        for key in keys:
            if self.exists(key):
                values.insert(
                    key, self.value(key, KINDS.get(chr(gtsam.Symbol(key).chr()), "Vector"))
                )
        return values

    def solved(self, newest: gtsam.Values) -> None:
        """A good update: its newest states are remembered, and every ``KEEP_EVERY``
        updates the window's estimate is kept (after a failed update the solver restarts
        from the last one kept and the states each later frame had when it was the newest)."""
        self.stale = True
        self.since_kept.append(newest)
        if len(self.since_kept) >= KEEP_EVERY:
            self.keep()

    def keep(self) -> None:
        if self.stale:
            self.kept, self.stale, self.since_kept = self.window(), False, []

    def set_whole(self, values: gtsam.Values) -> None:
        """The segment's states are ``values`` (a restart's, or the batch pass's)."""
        self.kept, self.stale, self.since_kept = values, False, []

    def whole(self) -> gtsam.Values:
        """Every state of the segment: the frozen ones and the window's."""
        self.keep()
        values = gtsam.Values(self.kept)
        values.insert_or_assign(self.frozen)
        return values

    def last_good(self) -> gtsam.Values:
        """After a failed update the smoother may hold half of it: the estimate kept last
        and the frozen states, with each later frame's states as they were estimated when
        that frame was the newest."""
        values = gtsam.Values(self.kept)
        values.insert_or_assign(self.frozen)
        for newest in self.since_kept:
            values.insert_or_assign(newest)
        return values

    def read(self, key: int, kind: str) -> Any:
        """One state's estimate (None when there is none): the window's newest, else the
        state frozen when it left the window, else the estimate kept or set last."""
        if self.stale and self.exists(key):
            return self.value(key, kind)
        for values in (self.frozen, self.kept):
            if values.exists(key):
                return getattr(values, f"at{kind}")(key)
        return None

    def _last(self, key: int, values: gtsam.Values) -> Any:
        return self._read(key) if key in self.stamps else typed_value(values, key)

    def _read(self, key: int) -> Any:
        return self.value(key, KINDS.get(chr(gtsam.Symbol(key).chr()), "Vector"))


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
