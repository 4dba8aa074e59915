"""What the tracking does when it cannot trust the frames: solver failures, gaps, searches.

A numerical failure the graph recovered from by a new segment leaves the frames around it
uncertified (``solver_recovered``); a registration re-acquired after a gap says whether the
bridge across it held (``close_gap``); a frame nothing was trusted at is searched for in the
map when the loss monitor says it is time (``relocalise_frame``): a place within the gate of
the bridge anchors the frame, a place further off starts a new segment there.
"""

from __future__ import annotations

import time
from typing import TYPE_CHECKING

import numpy as np

from paloc.engine.diagnostics import Row, elapsed_ms
from paloc.engine.frames import Frame
from paloc.engine.quality import FrameTrust
from paloc.engine.trust import LOST, tangent
from paloc.engine.zupt import StopTracker

if TYPE_CHECKING:
    from paloc.engine.initialization import InitResult
    from paloc.engine.tracking import Tracker
    from paloc.engine.trust import Assessment


def solver_recovered(tracker: Tracker, failure: Row) -> None:
    """A numerical failure stabilising did not fix: the graph started a new segment at
    the failing frame, from its last good state under weak priors. The frames within
    ``graph.recovery_flag_seconds`` of it are not certified (the new segment's velocity
    and bias start loose, and the old one ends on what could not be solved), the
    stillness test and the IMU's prediction start afresh, as after a relocalisation."""
    k, t = failure["frame"], failure["t"]
    window = tracker.cfg.graph.recovery_flag_seconds
    tracker.solver_reason = (
        f"the solver failed at frame {k} ({failure['error']}); a new graph segment starts there"
    )
    tracker.solver_flag_until = t + window
    for rec in reversed(tracker.track.trust):
        if rec.stamp < t - window:
            break
        rec.solver = rec.solver or tracker.solver_reason
    tracker.segment_start = k
    tracker.stops = StopTracker(tracker.cfg.zupt.margin_frames)  # no NM across segments
    tracker.m_prev = None
    last = next((e for e in reversed(tracker.track.events) if "error" in e), None)
    if last is not None and last["frames"][1] == k - 1:
        last["frames"][1] = k  # it fails again at the next frame: one event
        last["failures"] += 1
        last["solved"] = failure["solved"]
        return
    tracker.track.events.append(
        {"frame": k, "t": t, "event": "solver failure: new graph segment",
         "error": failure["error"], "frames": [k, k], "failures": 1,
         "solved": failure["solved"]}
    )  # fmt: skip


def solver_warnings(tracker: Tracker) -> list[str]:
    window = tracker.cfg.graph.recovery_flag_seconds
    out: list[str] = []
    for e in tracker.track.events:
        if "error" not in e:
            continue
        a, b = e["frames"]
        at = f"frame {a}" if a == b else f"every frame from {a} to {b}"
        out.append(
            f"the solver failed numerically at {at} ({e['error']}): the graph goes on "
            f"in a new segment from the last good state, and the frames within "
            f"{window:g} s are not certified"
        )
    return out


def close_gap(tracker: Tracker, a: Assessment) -> None:
    """A registration re-acquired after a gap: the gap's frames were bridged if the
    bridge ended near where the registration put the run, else they were lost."""
    tc = tracker.cfg.tracking
    gap: list[FrameTrust] = []
    for rec in reversed(tracker.track.trust[:-1]):
        if rec.trusted:
            break
        gap.append(rec)
    consistent = a.innovation_trans <= tc.bridge_tolerance
    end = f"re-acquired {a.innovation_trans:.2f} m from the bridge"
    for rec in gap:
        if consistent and rec.state == LOST:
            rec.state = "bridging"
        if not consistent:
            rec.state = LOST
        rec.reason = f"{rec.reason}; {end}"


def relocalise_frame(tracker: Tracker, f: Frame, stamp: float, record: FrameTrust) -> Row:
    """Relocalise a frame nothing was trusted at, when the monitor says it is time; the
    search's diagnostics columns."""
    kind = tracker.monitor.search_due(stamp)
    if kind is None:
        return {}
    T_k = tracker.graph.pose(tracker.k)
    radius, yaw_tol = tracker.monitor.search_envelope(stamp)
    t0 = time.perf_counter()
    assert tracker.relocalise is not None  # called only where the tracker relocalises
    found = tracker.relocalise(kind, f.step.points, T_k, radius, yaw_tol)
    columns = {
        "search": f"{kind}: {'found' if found is not None else 'nothing'}",
        "ms_search": round(elapsed_ms(t0), 2),
    }
    if found is not None:
        _relocalised(tracker, f, stamp, record, kind, found)
    return columns


def _relocalised(
    tracker: Tracker, f: Frame, stamp: float, record: FrameTrust, kind: str, found: InitResult
) -> None:
    """A search placed the frame: within the gate of the bridge, the bridge was right and
    the registration anchors the frame; else the bridge's frames are lost and the next
    frame starts a new segment where the search found the run."""
    T_k = tracker.graph.pose(tracker.k)
    xi = tangent(T_k, found.T)
    moved, turned = float(np.linalg.norm(xi[3:])), float(np.linalg.norm(xi[:3]))
    tracker.track.events.append(
        {"frame": tracker.k, "t": stamp, "event": f"relocalised ({kind})",
         "moved_m": round(moved, 3), "turned_deg": round(float(np.rad2deg(turned)), 2),
         "fitness": round(found.fitness, 4)}
    )  # fmt: skip
    tc = tracker.cfg.tracking
    tracker.monitor.trust(stamp, found.fitness, reset=True)
    if moved <= tc.gate_trans and turned <= tc.gate_rot:
        # the bridge was right: the found registration anchors this frame
        m = tracker.matcher.match(f.step.points, found.T)
        if m.mode != "skipped":
            assert m.information is not None  # a registration that was not skipped
            tracker.graph.add_map_factor(tracker.k, m.T, m.information, robust_kernel=False)
            tracker.update_graph(stamp)
        record.trusted, record.state, record.reason = True, "tracking", ""
        return
    # the bridge was wrong: its frames are lost, and the next frame starts a new segment
    tracker.jump = found.T
    why = f"a search found the run {moved:.2f} m / {np.rad2deg(turned):.1f} deg off the bridge"
    for rec in reversed(tracker.track.trust[:-1]):
        if rec.trusted:
            break
        rec.state, rec.reason = LOST, why
    record.state, record.reason = LOST, why
