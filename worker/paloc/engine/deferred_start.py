"""A deferred start: placing a tracked run in the map when its first scan could not.

(A run lost later is searched for by ``relocaliser.Relocaliser`` during tracking.)

A deferred start (``deferred_start``): the first scan fits the map at several places, or
anywhere along a featureless passage. The run is tracked from the first candidate with the
whole engine (the map factors keep it right across the passage, the IMU carries the
distance), and every few frames the current scan is tried from the estimate as seen from each
family of candidates, under the initialisation's acceptance tests. The first scan placed
gives the slide between the track and the map, and frame 0 is moved by it.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass

import numpy as np

from paloc.engine.initialization import (
    DegenerateStartError,
    initialise,
    relocalise,
    yaw_between,
)
from paloc.engine.inputs import Inputs
from paloc.engine.start import FirstScan, Start, given_start
from paloc.engine.tracking import Tracker

log = logging.getLogger(__name__)


@dataclass
class Probe:
    """Watches a pass tracked from ``candidates[0]`` for a scan that places the run.

    ``found`` ends up (T0, info) when a scan placed the run in the first family (frame 0's
    pose), (None, {"family": i}) when it confirmed family i instead.
    """

    refused: DegenerateStartError
    inputs: Inputs
    until: float = float("inf")  # bag time after which the pass gives up
    last_try: np.ndarray | None = None
    tracked: float = 0.0  # s of the bag tracked so far
    found: tuple | None = None

    def __call__(self, tracker: Tracker, k: int, frame) -> bool:
        stamp = frame.scan.stamp
        cfg = self.inputs.cfg.init
        if k == 0:
            self.until = stamp + cfg.deferred_seconds
        stamps = tracker.track.stamps
        self.tracked = stamp - stamps[0] if stamps else 0.0
        if stamp > self.until:
            return True
        self.found = self._try(tracker.graph, k, frame.step.points, stamp)
        return self.found is not None

    def _try(self, graph, k: int, points: np.ndarray, stamp: float) -> tuple | None:
        """(T0, info) once the scan of frame k is placed in the map without doubt."""
        cfg = self.inputs.cfg
        T_k = graph.pose(k)
        moved = (
            self.last_try is None
            or np.linalg.norm(T_k[:3, 3] - self.last_try) > cfg.init.deferred_moved
        )
        if k == 0 or k % cfg.init.deferred_every or not moved:
            return None
        self.last_try = T_k[:3, 3].copy()
        refused = self.refused
        C0_inv = np.linalg.inv(refused.candidates[0])
        starts = []
        for C in refused.candidates:  # the other families, seen from this track
            M = C @ C0_inv
            starts.append((M @ T_k, [M[:3, :3] @ d for d in refused.directions]))
        found = relocalise(self.inputs.prior, points, starts, cfg.init, cfg.num_threads)
        if found is None:
            return None
        # the family whose view of this track the scan confirmed
        family = int(np.argmin([yaw_between(found.T, S) for S, _ in starts]))
        if family:  # track again from that family's candidate: its shift is then a pure slide
            return None, {"family": family}
        # only the slide along the free directions: the track's rotation and lateral position
        # are right (map factors all along), one scan's refinement is rougher (mrad of pitch,
        # which 10 m back at frame 0 is centimetres of height)
        offset = found.T[:3, 3] - T_k[:3, 3]
        slide = sum(((offset @ d) * d for d in refused.directions), np.zeros(3))
        T0 = graph.pose(0)
        T0[:3, 3] += slide
        info = {
            "frame": k,
            "t": stamp,
            "fitness": found.fitness,
            "rmse": found.rmse,
            "shift_m": float(np.linalg.norm(slide)),
            "directions": [np.asarray(d).round(6).tolist() for d in refused.directions],
            "first_scan": str(refused),
        }
        return T0, info


def deferred_start(
    inputs: Inputs, first: FirstScan, refused: DegenerateStartError, progress=None, cancel=None
) -> Start:
    """Frame 0 of a run whose first scan cannot fix it: tracked from the first candidate
    until a later scan is placed in the map, then refined from the moved pose.

    In a featureless passage every place along it fits the first scan; the map factors keep
    the track right across the passage except for one slide along it, and the IMU carries the
    distance. Where the scan first sees the end of the passage, ``relocalise`` finds the slide
    (and which of a symmetric pair the start was), and the same shift moves frame 0. If the
    scan confirms another family, the run is tracked again from that family's candidate.
    """
    log.info("start is degenerate (%s); tracking until a later scan fixes it", refused)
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
            return Start(init.T, None, {**init.to_dict(), "deferred": info})
        i = info["family"]  # the scan confirmed another family: track from it
        refused.candidates.insert(0, refused.candidates.pop(i))  # free lines are shared
        probe = Probe(refused, inputs)
    raise type(refused)(
        f"{refused}; no later scan could fix it either ({probe.tracked:.0f} s of the bag tracked, "
        f"init.deferred_seconds = {inputs.cfg.init.deferred_seconds:g})",
        refused.candidates,
        refused.directions,
    )
