"""Loss detection: is this frame's map registration trustworthy, is the front end's step, and
is the run tracking, bridging a gap, or lost?

A registration is trusted when it fits (its inlier share has not collapsed against the recent
trusted ones) and agrees with the prediction (the IMU, or the odometry before the IMU's
velocity has settled) within a gate that widens while nothing is trusted. A front-end step is
trusted when it agrees with the IMU's within its own uncertainty. What is not trusted never
enters the graph; where nothing can be trusted the poses are bridged by what is left, and
after a while the run counts as lost and is searched for (``relocaliser.py``).
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from paloc.core.arrays import FloatArray
from paloc.engine.config import TrackingConfig

if TYPE_CHECKING:
    from paloc.engine.map_factor import MapMatch

TRACKING, BRIDGING, LOST = "tracking", "bridging", "lost"


def tangent(T_from: FloatArray, T_to: FloatArray) -> FloatArray:
    """Log(T_from^-1 T_to) in gtsam's order [rot, trans] (right perturbation)."""
    import gtsam

    return gtsam.Pose3.Logmap(gtsam.Pose3(np.linalg.inv(T_from) @ T_to))


@dataclass
class Assessment:
    """The verdict on one frame's map registration."""

    trusted: bool
    reason: str = ""  # why not (empty when trusted)
    # what failed: "skipped" (too few correspondences), "fitness" (a collapse), "jump" (the
    # registration left the prediction: the scan fits elsewhere), "disabled"
    failure: str = ""
    reacquired: bool = False  # the first trusted one after a gap
    innovation_trans: float = float("nan")  # m, registration - prediction
    innovation_rot: float = float("nan")  # rad


class LossMonitor:
    """Per-frame trust decisions and the tracking state they add up to."""

    def __init__(self, cfg: TrackingConfig, frame_period: float = 0.1):
        self.cfg = cfg
        self.frame_period = frame_period
        self.state = TRACKING
        self.last_trusted: float | None = None
        self.fitness: deque[float] = deque(maxlen=max(cfg.fitness_window, 1))
        self.odometry_failures = 0
        self.front_end_failed = False
        self.last_search = -np.inf
        self.last_global = -np.inf

    def untrusted_for(self, stamp: float) -> float:
        """Seconds since the last trusted registration (0 before the first)."""
        return 0.0 if self.last_trusted is None else max(stamp - self.last_trusted, 0.0)

    def reference_fitness(self) -> float | None:
        return float(np.median(self.fitness)) if self.fitness else None

    def assess(self, m: MapMatch | None, T_guess: FloatArray, stamp: float) -> Assessment:
        """Trust this frame's registration ``m`` (a ``MapMatch``) or say why not."""
        cfg = self.cfg
        if m is None:
            return self._untrusted(stamp, "map factor disabled", "disabled")
        if m.mode == "skipped":
            return self._untrusted(stamp, f"map factor skipped: {m.reason}", "skipped")
        xi = tangent(T_guess, m.T)
        a = Assessment(
            False,
            innovation_trans=float(np.linalg.norm(xi[3:])),
            innovation_rot=float(np.linalg.norm(xi[:3])),
        )
        ref = self.reference_fitness()
        floor = max(cfg.min_fitness, cfg.fitness_drop * ref if ref is not None else 0.0)
        t = self.untrusted_for(stamp)
        gate_t = cfg.gate_trans + cfg.gate_growth_trans * t
        gate_r = cfg.gate_rot + cfg.gate_growth_rot * t
        if m.fitness < floor:
            recent = f", recent {ref:.2f}" if ref is not None else ""
            a.reason = f"fitness {m.fitness:.2f} < {floor:.2f}{recent}"
            a.failure = "fitness"
        elif a.innovation_trans > gate_t or a.innovation_rot > gate_r:
            a.reason = (
                f"registration {a.innovation_trans:.2f} m / {np.rad2deg(a.innovation_rot):.1f} deg "
                f"from the prediction (gate {gate_t:.2f} m / {np.rad2deg(gate_r):.1f} deg)"
            )
            a.failure = "jump"
        if a.reason:
            self._untrusted(stamp, a.reason)
            return a
        a.trusted = True
        a.reacquired = t > 1.5 * self.frame_period
        self.trust(stamp, m.fitness)
        return a

    def trust(self, stamp: float, fitness: float, reset: bool = False) -> None:
        """A registration was trusted at ``stamp`` (``reset``: found by a search, so the
        fitness the place allows starts afresh)."""
        if reset:
            self.fitness.clear()
        self.fitness.append(float(fitness))
        self.last_trusted = stamp
        self.state = TRACKING
        self.front_end_failed = False

    def _untrusted(self, stamp: float, reason: str, failure: str = "") -> Assessment:
        t = self.untrusted_for(stamp)
        lost = self.front_end_failed or t >= self.cfg.lost_after
        self.state = LOST if lost else BRIDGING
        return Assessment(False, reason, failure=failure)

    # -- the front end ----------------------------------------------------------------------
    def check_odometry(self, xi: FloatArray, free: FloatArray | None) -> tuple[bool, float, float]:
        """Does the front end's step agree with the IMU's? ``xi``: their difference (tangent,
        [rot, trans]); ``free`` (6, d): directions the scan cannot measure, where the front end
        slides legitimately (a corridor's axis) and which are left out. Returns (agrees, the
        translation m and rotation rad they differ by).

        The gate is metric, not in the odometry factor's sigmas: KISS-ICP's steps differ
        from the IMU's by up to 26 of those sigmas in normal tracking (a corridor), while a
        front end that failed at a fast turn is off by degrees or tens of centimetres.
        """
        cfg = self.cfg
        if free is not None and free.size:
            Q, _ = np.linalg.qr(free)
            xi = xi - Q @ (Q.T @ xi)
        trans, rot = float(np.linalg.norm(xi[3:])), float(np.linalg.norm(xi[:3]))
        ok = trans <= cfg.odometry_gate_trans and rot <= cfg.odometry_gate_rot
        self.odometry_failures = 0 if ok else self.odometry_failures + 1
        if self.odometry_failures >= cfg.odometry_reset_after:
            self.front_end_failed = True
        return ok, trans, rot

    def front_end_restarted(self) -> None:
        self.odometry_failures = 0

    # -- recovery ---------------------------------------------------------------------------
    def search_due(self, stamp: float) -> str | None:
        """ "local", "global" or None: which relocalisation to try at this frame."""
        cfg = self.cfg
        if not cfg.recover or self.state == TRACKING:
            return None
        t = self.untrusted_for(stamp)
        if t < cfg.relocalise_after and not self.front_end_failed:
            return None
        if stamp - self.last_search < cfg.relocalise_every:
            return None
        self.last_search = stamp
        if self.state == LOST and stamp - self.last_global >= cfg.global_every:
            self.last_global = stamp
            return "global"
        return "local"

    def search_envelope(self, stamp: float) -> tuple[float, float]:
        """Radius (m) and yaw tolerance (rad) around the prediction a local search covers:
        how far the bridge can have drifted since the last trusted registration."""
        cfg, t = self.cfg, self.untrusted_for(stamp)
        return (
            cfg.relocalise_radius + cfg.relocalise_radius_rate * t,
            cfg.relocalise_yaw + cfg.relocalise_yaw_rate * t,
        )
