"""Confirming the start with later scans: where the first scan alone cannot place the run.

The first scan may fit several places (a hall of identical pillars, a near-symmetric room)
or a featureless passage anywhere along it. Each such place is a *family* of candidates: a
refined pose, and the world directions it may still slide along (none for a discrete
place). While the run is tracked from the first family, every few frames the current scan is
tried from the estimate as seen from each family, under the initialisation's acceptance
tests (``relocalise``); a family is confirmed when ``init.confirm_hits`` such scans in a row
place the run in it (``Vote``): it must keep fitting as the sensor moves.

- ``StartWatch`` watches the tracking pass of an automatic start: the start must keep
  tracking over its first seconds of motion, and when another place fitted the first scan
  almost as well (``init.confirm_margin``) the later scans must vote for this one. If they
  vote for another, or the tracking breaks off, the pass stops and the run starts again.
- ``deferred_start`` places a start the first scan could not fix at all (ambiguous, or
  degenerate along a passage): tracked from the first family until a vote, then frame 0 moved
  by the slide the confirming scan found (the track's rotation and lateral position are right,
  map factors all along; the IMU carried the distance).
"""

from __future__ import annotations

import bisect
import logging
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from paloc.core.arrays import FloatArray
from paloc.engine.frames import Frame
from paloc.engine.graph import PalocGraph
from paloc.engine.initialization import (
    DegenerateStartError,
    InitResult,
    initialise,
    relocalise,
    yaw_between,
)
from paloc.engine.inputs import Inputs
from paloc.engine.start import FirstScan, Start, given_start
from paloc.engine.tracking import Tracker

log = logging.getLogger(__name__)


@dataclass
class Vote:
    """Later scans voting for one of the families of a start tracked from ``candidates[0]``."""

    inputs: Inputs
    candidates: list[FloatArray]
    directions: list[FloatArray]
    last_try: FloatArray | None = None
    family: int | None = None  # the family the latest scans placed the run in ...
    hits: int = 0  # ... and how many in a row
    tries: int = 0

    def __call__(
        self, graph: PalocGraph, k: int, points: FloatArray
    ) -> tuple[int, InitResult] | None:
        """(family, the confirming scan's pose) once ``confirm_hits`` scans in a row placed
        the run in the same family; None while undecided (or not yet time to try)."""
        cfg = self.inputs.cfg
        T_k = graph.pose(k)
        moved = (
            self.last_try is None
            or np.linalg.norm(T_k[:3, 3] - self.last_try) > cfg.init.deferred_moved
        )
        if k == 0 or k % cfg.init.deferred_every or not moved:
            return None
        self.last_try = T_k[:3, 3].copy()
        self.tries += 1
        C0_inv = np.linalg.inv(self.candidates[0])
        starts: list[tuple[FloatArray, list[FloatArray]]] = []
        for C in self.candidates:  # every family's view of this track
            M = C @ C0_inv
            starts.append((M @ T_k, [M[:3, :3] @ d for d in self.directions]))
        # discrete places must be told apart clearly; along a passage the slide decides
        margin = cfg.init.ambiguity_margin if self.directions else cfg.init.confirm_margin
        found = relocalise(self.inputs.prior, points, starts, cfg.init, cfg.num_threads, margin)
        if found is None:
            self.hits = 0
            return None
        # the family whose view of this track the scan confirmed (nearest in place and yaw)
        family = int(
            np.argmin(
                [
                    np.linalg.norm(found.T[:3, 3] - S[:3, 3])
                    + cfg.map_factor.char_length * yaw_between(found.T, S)
                    for S, _ in starts
                ]
            )
        )
        self.hits = self.hits + 1 if family == self.family else 1
        self.family = family
        if self.hits < cfg.init.confirm_hits:
            return None
        return family, found


@dataclass
class Probe:
    """Watches a pass tracked from ``refused.candidates[0]`` for the scans that place the run.

    ``found`` ends up (T0, info) when they placed it in the first family (frame 0's pose),
    (None, {"family": i}) when they confirmed family i instead.
    """

    refused: DegenerateStartError
    inputs: Inputs
    until: float = float("inf")  # bag time after which the pass gives up
    tracked: float = 0.0  # s of the bag tracked so far
    found: tuple[FloatArray | None, dict[str, Any]] | None = None
    vote: Vote = field(init=False)

    def __post_init__(self) -> None:
        self.vote = Vote(self.inputs, self.refused.candidates, self.refused.directions)

    def __call__(self, tracker: Tracker, k: int, frame: Frame) -> bool:
        stamp = frame.scan.stamp
        if k == 0:
            self.until = stamp + self.inputs.cfg.init.deferred_seconds
        stamps = tracker.track.stamps
        self.tracked = stamp - stamps[0] if stamps else 0.0
        if stamp > self.until:
            return True
        voted = self.vote(tracker.graph, k, frame.step.points)
        if voted is None:
            return False
        family, found = voted
        if family:  # track again from that family's candidate: its shift is then a pure slide
            self.found = None, {"family": family}
            return True
        self.found = (
            self._first_pose(tracker.graph, k, found),
            {
                "frame": k,
                "t": stamp,
                "fitness": found.fitness,
                "rmse": found.rmse,
                "directions": [np.asarray(d).round(6).tolist() for d in self.refused.directions],
                "first_scan": str(self.refused),
            },
        )
        return True

    def _first_pose(self, graph: PalocGraph, k: int, found: InitResult) -> FloatArray:
        """Frame 0 from the confirming scan: moved by the slide along the free directions only
        (one scan's refinement is rougher in rotation, mrad of pitch that 10 m back at frame 0
        are centimetres of height), or, for a discrete place, the first scan's own fit."""
        if not self.refused.directions:
            return np.array(self.refused.candidates[0], float)
        offset = found.T[:3, 3] - graph.pose(k)[:3, 3]
        slide = sum(((offset @ d) * d for d in self.refused.directions), np.zeros(3))
        T0 = graph.pose(0)
        T0[:3, 3] += slide
        return T0


def deferred_start(
    inputs: Inputs,
    first: FirstScan,
    refused: DegenerateStartError,
    progress: Callable[[int, int], None] | None = None,
    cancel: Callable[[], bool] | None = None,
) -> Start:
    """Frame 0 of a run whose first scan cannot fix it: tracked from the first candidate
    until later scans place it in the map, then refined from the moved pose. If they confirm
    another family, the run is tracked again from that family's candidate."""
    log.info("start is not certain (%s); tracking until later scans fix it", refused)
    probe = Probe(refused, inputs)
    for _ in range(len(refused.candidates)):
        start = given_start(inputs, first, refused.candidates[0], warn=False)
        # the free direction stays free: a weak measurement along it would pull the track
        # towards the map and bend the shift that places frame 0
        tracker = Tracker(inputs, start, weak_directions=False, watch=probe, recover=False)
        tracker.run(progress, cancel)
        if probe.found is None:
            break
        T0, info = probe.found
        if T0 is not None:
            cfg = inputs.cfg
            init = initialise(inputs.prior, first.points, cfg.init, first.acc, T0, cfg.num_threads)
            init.method = "deferred"
            info["shift_m"] = float(np.linalg.norm(init.T[:3, 3] - refused.candidates[0][:3, 3]))
            others = list(refused.candidates[1:])
            return Start.of(init, others, deferred=info)
        i = info["family"]  # the scans confirmed another family: track from it
        refused.candidates.insert(0, refused.candidates.pop(i))  # free lines are shared
        probe = Probe(refused, inputs)
    raise type(refused)(
        f"{refused}; no later scan could fix it either ({probe.tracked:.0f} s of the bag tracked, "
        f"init.deferred_seconds = {inputs.cfg.init.deferred_seconds:g})",
        refused.candidates,
        refused.directions,
    )


@dataclass
class StartWatch:
    """Watches the tracking pass of an automatic start (see the module docstring).

    ``restart`` ends up the reason to start again, with ``family`` the index of the
    candidate to start from (None: confirm all of them, a deferred start); ``summary()`` is
    what ``run.json`` records.
    """

    inputs: Inputs
    start: Start
    restart: str | None = None
    family: int | None = None
    confirmed: bool = False  # tracked over the first seconds of motion
    voted: bool = False  # later scans confirmed it against the places that fitted as well
    moving_since: float | None = None
    vote: Vote | None = field(init=False)

    def __post_init__(self) -> None:
        cfg = self.inputs.cfg.init
        tentative = self.start.tentative
        places = self.candidates[: cfg.confirm_places]
        self.vote = Vote(self.inputs, places, []) if tentative else None

    @property
    def candidates(self) -> list[FloatArray]:
        return [self.start.T, *self.start.alternatives]

    @property
    def _max_tries(self) -> int:
        return self.inputs.cfg.init.confirm_tries

    def __call__(self, tracker: Tracker, k: int, frame: Frame) -> bool:
        stamp = frame.scan.stamp
        if not self.confirmed and (self._broke_off(tracker, stamp) or self._searched(tracker)):
            return True
        if self.vote is not None and not self.voted and self.vote.tries < self._max_tries:
            voted = self.vote(tracker.graph, k, frame.step.points)
            if voted is not None:
                self.voted = True
                if voted[0]:
                    self.family = voted[0]
                    self.restart = (
                        f"later scans placed the run at another place (family {voted[0]})"
                    )
                    return True
        return False

    def _searched(self, tracker: Tracker) -> bool:
        """Over the first seconds of motion, a run that had to be searched for again and
        again did not keep tracking either (a wrong place fits each scan locally, but not the
        motion; one search is what a hole in the recording needs)."""
        found = [e for e in tracker.track.events if e["event"].startswith("relocalised")]
        if len(found) >= 2:
            self.restart = (
                f"the start did not keep tracking: the run had to be searched for "
                f"{found[0]['t'] - tracker.graph.stamps[0]:.1f} and "
                f"{found[1]['t'] - tracker.graph.stamps[0]:.1f} s after it"
            )
        return len(found) >= 2

    def _broke_off(self, tracker: Tracker, stamp: float) -> bool:
        """The first seconds of motion: a gap without a trusted registration ends the pass."""
        cfg = self.inputs.cfg.init
        graph, monitor = tracker.graph, tracker.monitor
        t0 = graph.stamps[0]
        # frames, not seconds, without a trusted registration: a hole in the recording has
        # no frames to fail on
        last = monitor.last_trusted if monitor.last_trusted is not None else -np.inf
        untrusted = len(graph.stamps) - bisect.bisect_right(graph.stamps, last)
        period = (graph.stamps[-1] - t0) / max(len(graph.stamps) - 1, 1) or 0.1
        if untrusted * period > cfg.confirm_gap:
            self.restart = (
                f"the start did not keep tracking: {untrusted} frames without a trusted "
                f"registration {stamp - t0:.1f} s after it"
            )
            return True
        moved = float(np.linalg.norm(graph.pose(graph.n - 1)[:3, 3] - graph.pose(0)[:3, 3]))
        if self.moving_since is None and moved > 0.2:
            self.moving_since = stamp
        if self.moving_since is not None:
            long_enough = stamp - self.moving_since >= cfg.confirm_seconds
            self.confirmed = long_enough and moved >= cfg.confirm_distance
        return False

    def summary(self) -> dict[str, Any]:
        out: dict[str, Any] = {"tracked_first_seconds": self.confirmed}
        if self.vote is not None:
            out.update(voted=self.voted, tries=self.vote.tries, places=len(self.vote.candidates))
        return out
