"""The PALoc factor graph (Fig. 2): one state per LiDAR frame, ISAM2 online over a fixed lag
(``online_solver``), LM batch over the whole graph at the end.

States: X(k) body pose in the map frame; with an IMU also V(k) velocity and B(j) biases, one
per ``imu.bias_interval`` seconds; one gravity direction G(0) shared by all NG factors.
Factors: prior on X(0) from the initial alignment, LO (BetweenFactorPose3), IM (ImuFactor on
the bias of the interval, plus a bias random-walk link between intervals), ZV (V(k) = 0), NM
(identity between X(k-1), X(k)), NG (gravity_factor), DM (robust Gaussian prior from
map_factor).
Every factor of a solved update is also kept in ``self.graph`` so the batch pass sees the
whole problem. A solve that fails numerically is stabilised and solved again
(``solver_failures``); when that does not help, the graph closes the current *segment* there
and starts a new one at the newest frame, from its last good state under weak priors
(``Segment``): the run goes on, and the batch pass and the marginals treat each segment on
its own.
"""

from __future__ import annotations

import bisect
import time
from dataclasses import dataclass, field

import gtsam
import numpy as np
from gtsam.symbol_shorthand import B, G, V, X

from paloc.engine.config import EngineConfig
from paloc.engine.gravity_factor import make_gravity_factor
from paloc.engine.imu_factor import bias_link_sigmas
from paloc.engine.online_solver import OnlineSolver, solve_fresh
from paloc.engine.solver_failures import (
    check_finite,
    describe,
    named_keys,
    stabilising_priors,
    typed_value,
)


def _diag(rot: float, trans: float) -> gtsam.noiseModel.Diagonal:
    return gtsam.noiseModel.Diagonal.Sigmas(np.array([rot] * 3 + [trans] * 3))


def odometry_covariance(cfg: EngineConfig, extra_cov: np.ndarray | None) -> np.ndarray:
    """6x6 covariance (gtsam order) of one front-end step: nominal plus the conditioning extra."""
    oc = cfg.odometry
    cov = np.diag(np.array([oc.sigma_rot] * 3 + [oc.sigma_trans] * 3) ** 2)
    return cov + extra_cov if extra_cov is not None else cov


def robust(cfg_name: str, k: float, base):
    if cfg_name == "huber":
        return gtsam.noiseModel.Robust.Create(gtsam.noiseModel.mEstimator.Huber.Create(k), base)
    if cfg_name == "cauchy":
        return gtsam.noiseModel.Robust.Create(gtsam.noiseModel.mEstimator.Cauchy.Create(k), base)
    return base


@dataclass
class GraphStats:
    factors: dict[str, int] = field(default_factory=dict)
    isam_ms: list[float] = field(default_factory=list)

    def count(self, name: str) -> None:
        self.factors[name] = self.factors.get(name, 0) + 1


@dataclass
class Segment:
    """A closed part of the graph, solved on its own: the frames from ``first`` up to the
    next segment's first, its factors, and their estimate (the last good one while
    tracking, the batch pass's after smoothing). It may hold states of the frame the next
    segment starts at; those are the next segment's."""

    first: int
    graph: gtsam.NonlinearFactorGraph
    values: gtsam.Values


KEEP_EVERY = 50  # frames between full estimates kept for a restart
RESTARTS = 3  # stabilised fresh solves of the segment before a new segment starts


class PalocGraph:
    def __init__(self, cfg: EngineConfig, use_imu: bool):
        self.cfg = cfg
        self.use_imu = use_imu
        self.online = self._session()
        self.graph = gtsam.NonlinearFactorGraph()  # the current segment's solved factors
        self.initial = gtsam.Values()  # the current segment's initial values
        self.new_factors = gtsam.NonlinearFactorGraph()
        self.new_values = gtsam.Values()
        self._estimate = gtsam.Values()
        self._stale = False  # the online solver holds a newer solution than _estimate
        self._since_kept: list[gtsam.Values] = []  # each good update's newest states
        self._unsolved = False  # ISAM2 holds nothing of the current segment
        self.segments: list[Segment] = []  # the closed ones, oldest first
        self.segment_first = 0  # first frame of the current segment
        # numerical failures that started a new segment: frame, t, error, solved
        self.recoveries: list[dict] = []
        self.n = 0
        self.stamps: list[float] = []
        self.has_gravity = False
        self.stats = GraphStats()
        self.bias_of: list[int] = []  # frame k -> index j of its bias state B(j)
        self.bias_starts: list[float] = []  # stamp at which B(j) begins
        self.bias_last: list[float] = []  # stamp of the last frame B(j) serves

    def _params(self) -> gtsam.ISAM2Params:
        params = gtsam.ISAM2Params()
        params.setRelinearizeThreshold(self.cfg.graph.relinearize_threshold)
        params.relinearizeSkip = self.cfg.graph.relinearize_skip
        if self.cfg.graph.factorization == "qr":
            params.factorization = gtsam.ISAM2Params.Factorization.QR
        return params

    def _session(self) -> OnlineSolver:
        return OnlineSolver(self._params(), self.cfg.graph.lag_seconds)

    def _timestamps(self, values: gtsam.Values) -> dict[int, float]:
        """When each state of ``values`` was last measured (the online window keeps a state
        until its stamp is ``graph.lag_seconds`` old): a frame's pose and velocity at the
        frame, a bias at the last frame it serves, gravity (shared) at the newest frame;
        the newest bias and gravity are refreshed at each update."""
        newest = self.stamps[-1]
        out = {}
        for key in values.keys():  # noqa: SIM118 - gtsam.Values does not iterate
            sym = gtsam.Symbol(key)
            char, index = chr(sym.chr()), sym.index()
            if char in "xv":
                out[key] = self.stamps[index]
            elif char == "b":
                out[key] = self.bias_last[index]
            else:
                out[key] = newest
        if self.use_imu:
            out[B(self.bias_of[-1])] = newest
        if self.has_gravity:
            out[G(0)] = newest
        return out

    # -- building ---------------------------------------------------------------------------
    def _add(self, name: str, factor) -> None:
        self.new_factors.add(factor)
        self.stats.count(name)

    def _insert(self, key: int, value) -> None:
        self.new_values.insert(key, value)
        self.initial.insert(key, value)

    def add_first(self, stamp: float, T0: np.ndarray, cov0: np.ndarray | None = None) -> None:
        g = self.cfg.graph
        noise = (
            gtsam.noiseModel.Gaussian.Covariance(cov0)
            if cov0 is not None
            else _diag(g.prior_sigma_rot, g.prior_sigma_trans)
        )
        self._insert(X(0), gtsam.Pose3(T0))
        self._add("prior", gtsam.PriorFactorPose3(X(0), gtsam.Pose3(T0), noise))
        if self.use_imu:
            self._insert(V(0), np.zeros(3))
            self._insert(B(0), gtsam.imuBias.ConstantBias())
            self.bias_of.append(0)
            self.bias_starts.append(stamp)
            self.bias_last.append(stamp)
            self._add(
                "prior",
                gtsam.PriorFactorVector(
                    V(0), np.zeros(3), gtsam.noiseModel.Isotropic.Sigma(3, 1.0)
                ),
            )
            self._add(
                "prior",
                gtsam.PriorFactorConstantBias(
                    B(0), gtsam.imuBias.ConstantBias(), self._bias_prior_noise()
                ),
            )
        self.stamps.append(stamp)
        self.n = 1

    def _bias_prior_noise(self) -> gtsam.noiseModel.Diagonal:
        ic = self.cfg.imu
        return gtsam.noiseModel.Diagonal.Sigmas(
            np.array([ic.bias_prior_acc] * 3 + [ic.bias_prior_gyr] * 3)
        )

    def add_frame(
        self,
        stamp: float,
        T_guess: np.ndarray,
        odom_delta: np.ndarray | None,
        velocity_guess: np.ndarray,
        pim=None,
        extra_cov: np.ndarray | None = None,
        anchor: np.ndarray | None = None,
    ) -> int:
        """New state k linked to k-1 by the odometry (and IMU when ``pim`` is given).

        ``extra_cov`` (6x6, tangent order) is added to the nominal odometry covariance: the
        front end registered the same scan geometry the map factor analysed, so where that
        geometry is weak or degenerate its relative pose is no better than the map's
        (``degeneracy.conditioning_covariance``), and the IMU and map carry the state there.
        ``odom_delta`` None: the front end's step is not trusted, only the IMU links the frame.
        ``anchor`` (6x6 covariance): a new segment starts at ``T_guess`` (a relocalised pose):
        no link to k-1 at all, a prior on the pose and a loose one on the velocity.
        """
        k = self.n
        self._insert(X(k), gtsam.Pose3(T_guess))
        if anchor is not None:
            self._add(
                "segment",
                gtsam.PriorFactorPose3(
                    X(k), gtsam.Pose3(T_guess), gtsam.noiseModel.Gaussian.Covariance(anchor)
                ),
            )
        elif odom_delta is not None:
            if extra_cov is not None and np.any(extra_cov):
                cov = odometry_covariance(self.cfg, extra_cov)
                noise = gtsam.noiseModel.Gaussian.Covariance(cov)
                self.stats.count("odometry_inflated")
            else:
                noise = _diag(self.cfg.odometry.sigma_rot, self.cfg.odometry.sigma_trans)
            self._add(
                "odometry",
                gtsam.BetweenFactorPose3(X(k - 1), X(k), gtsam.Pose3(odom_delta), noise),
            )
        elif pim is None or not self.use_imu:  # nothing links the frame: hold it loosely
            self._add(
                "pose_hold", gtsam.PriorFactorPose3(X(k), gtsam.Pose3(T_guess), _diag(1.0, 1.0))
            )
        if self.use_imu:
            self._insert(V(k), np.asarray(velocity_guess, float))
            j_prev = self.bias_of[k - 1]
            if anchor is not None:
                sigma = self.cfg.tracking.reloc_sigma_vel
                self._add(
                    "segment",
                    gtsam.PriorFactorVector(
                        V(k),
                        np.asarray(velocity_guess, float),
                        gtsam.noiseModel.Isotropic.Sigma(3, sigma),
                    ),
                )
            elif pim is not None:
                self._add("imu", gtsam.ImuFactor(X(k - 1), V(k - 1), X(k), V(k), B(j_prev), pim))
            else:  # keep V constrained when the IMU has a gap
                self._add(
                    "vel_hold",
                    gtsam.PriorFactorVector(
                        V(k),
                        np.asarray(velocity_guess, float),
                        gtsam.noiseModel.Isotropic.Sigma(3, 1.0),
                    ),
                )
            self._next_bias(k, stamp)
        self.stamps.append(stamp)
        self.n = k + 1
        return k

    def _next_bias(self, k: int, stamp: float) -> None:
        """Frame k keeps its predecessor's bias state, or opens the next interval's."""
        j = self.bias_of[k - 1]
        seconds = stamp - self.bias_starts[j]
        if seconds < self.cfg.imu.bias_interval:
            self.bias_of.append(j)
            self.bias_last[j] = stamp
            return
        self._insert(B(j + 1), self.bias(k - 1))
        noise = gtsam.noiseModel.Diagonal.Sigmas(bias_link_sigmas(self.cfg.imu, seconds))
        zero = gtsam.imuBias.ConstantBias()
        self._add("bias_walk", gtsam.BetweenFactorConstantBias(B(j), B(j + 1), zero, noise))
        self.bias_of.append(j + 1)
        self.bias_starts.append(stamp)
        self.bias_last.append(stamp)

    def add_map_factor(
        self, k: int, T_meas: np.ndarray, information: np.ndarray, robust_kernel: bool = True
    ) -> None:
        """DM at frame k. ``robust_kernel`` False for a registration re-acquired after a gap:
        the bridged chain has drifted, and the factor-level kernel would reject the very
        correction that brings it back."""
        mc = self.cfg.map_factor
        base = gtsam.noiseModel.Gaussian.Information(information)
        noise = robust(mc.robust, mc.robust_k, base) if robust_kernel else base
        self._add("map", gtsam.PriorFactorPose3(X(k), gtsam.Pose3(T_meas), noise))

    def add_zupt(self, k: int, acc_mean: np.ndarray | None) -> None:
        """ZV + NM for frame k (stationary since k-1), NG when an accelerometer mean is known."""
        zc = self.cfg.zupt
        if self.use_imu:
            self._add(
                "zv",
                gtsam.PriorFactorVector(
                    V(k), np.zeros(3), gtsam.noiseModel.Isotropic.Sigma(3, zc.sigma_vel)
                ),
            )
        if k > self.segment_first:
            self._add(
                "nm",
                gtsam.BetweenFactorPose3(
                    X(k - 1), X(k), gtsam.Pose3(), _diag(zc.sigma_nm_rot, zc.sigma_nm_trans)
                ),
            )
        if zc.gravity and acc_mean is not None and self.use_imu:
            # NG wants the direction of gravity; the raw mean also holds the accelerometer bias
            # (10 mg tilts it by 10 mrad), which the IMU factor is estimating anyway
            acc_mean = self.bias(k).correctAccelerometer(np.asarray(acc_mean, float))
        if zc.gravity and acc_mean is not None and np.linalg.norm(acc_mean) > 1.0:
            if not self.has_gravity:
                self._insert(G(0), np.array([0.0, 0.0, -1.0]))
                self._add(
                    "prior",
                    gtsam.PriorFactorPoint3(
                        G(0),
                        np.array([0.0, 0.0, -1.0]),
                        gtsam.noiseModel.Isotropic.Sigma(3, zc.gravity_prior_sigma),
                    ),
                )
                self.has_gravity = True
            self._add("ng", make_gravity_factor(X(k), G(0), acc_mean, zc.sigma_gravity))

    # -- solving ----------------------------------------------------------------------------
    def update(self, untrusted_for: float = 0.0) -> None:
        """One ISAM2 update with this frame's factors. A numerical failure (an indeterminate
        or non-finite system) is stabilised and solved again from scratch (``_restart``);
        if that does not help, a new segment starts at the newest frame (``_new_segment``;
        ``untrusted_for``: seconds since the last trusted map registration, which loosen its
        pose prior)."""
        t0 = time.perf_counter()
        try:
            if self._unsolved:  # nothing to update: the segment is solved from scratch
                raise RuntimeError("the segment has no solution yet")
            self.online.update(self.new_factors, self.new_values, self._timestamps(self.new_values))
            newest = self._newest_estimate()
            check_finite(newest, self._newest_keys())
            self.graph.push_back(self.new_factors)
            self._stale = True
            self._since_kept.append(newest)
            if len(self._since_kept) >= KEEP_EVERY:
                self._keep()
        except RuntimeError as error:
            self._set_whole(self._last_good())
            failure = self._restart(error)
            if failure is not None:
                self._new_segment(failure, untrusted_for)
        self.new_factors = gtsam.NonlinearFactorGraph()
        self.new_values = gtsam.Values()
        self.stats.isam_ms.append((time.perf_counter() - t0) * 1e3)

    def _keep(self) -> None:
        """Keep the window's estimate: after a failed update, the solver restarts from the
        last one kept and the states each later frame had when it was the newest."""
        if self._stale:
            self._estimate = self.online.window()
            self._stale = False
            self._since_kept = []

    def _set_whole(self, values: gtsam.Values) -> None:
        """The current segment's states are ``values`` (a restart's, or the batch pass's)."""
        self._estimate, self._stale, self._since_kept = values, False, []

    @property
    def estimate(self) -> gtsam.Values:
        """Every state of the current segment: those frozen when they left the online window,
        and the window's (per frame only the newest states are read: ``pose``, ``velocity``,
        ``bias`` ask the solver for one key each, the same numbers bit for bit)."""
        self._keep()
        values = gtsam.Values(self._estimate)
        values.insert_or_assign(self.online.frozen)
        return values

    def _last_good(self) -> gtsam.Values:
        """After a failed update the solver may hold half of it: the last estimate kept and
        the frozen states, with each later frame's states as they were estimated when that
        frame was the newest."""
        values = gtsam.Values(self._estimate)
        values.insert_or_assign(self.online.frozen)
        for newest in self._since_kept:
            values.insert_or_assign(newest)
        return values

    def _newest_estimate(self) -> gtsam.Values:
        """The newest states' estimate, key by key (what ``check_finite`` looks at)."""
        values = gtsam.Values()
        kinds = {"x": "Pose3", "b": "ConstantBias"}
        for key in self._newest_keys():
            if self.online.exists(key):
                kind = kinds.get(chr(gtsam.Symbol(key).chr()), "Vector")
                values.insert(key, self.online.value(key, kind))
        return values

    def _values_for(self, graph: gtsam.NonlinearFactorGraph) -> gtsam.Values:
        """Every state ``graph`` holds: the current estimate, else its initial value."""
        values, estimate = gtsam.Values(), self.estimate
        for key in graph.keyVector():
            source = estimate if estimate.exists(key) else self.initial
            values.insert(key, typed_value(source, key))
        return values

    def _solve(self, graph: gtsam.NonlinearFactorGraph, values: gtsam.Values):
        """A fresh online solver over ``graph`` from ``values``: (solver, estimate of every
        state); raises on failure."""
        lag = self.cfg.graph.lag_seconds
        return solve_fresh(self._params(), lag, graph, values, self._timestamps(values))

    def _restart(self, error: Exception) -> Exception | None:
        """A fresh ISAM2 over the whole segment and the new factors, from the last good
        estimate, after a weak prior on the variable the solver could not determine (or on
        the newest states); up to ``RESTARTS`` times. None when it solved, else the last
        error.

        A velocity or bias that only a missing or degenerate factor would have fixed makes
        the system indeterminate; a weak prior (1 m/s, the bias prior, 1 m / 1 rad) fixes it
        without moving a determined state measurably.
        """
        graph = gtsam.NonlinearFactorGraph(self.graph)
        graph.push_back(self.new_factors)
        for _ in range(RESTARTS):
            self.stats.count("solver_restart")
            for factor in self._stabilising(str(error)):
                graph.add(factor)
                self.stats.count("stabilising_prior")
            try:
                self.online, estimate = self._solve(graph, self._values_for(graph))
            except RuntimeError as again:
                error = again
                continue
            self.graph, self._unsolved = graph, False
            self._set_whole(estimate)
            return None
        return error

    def _new_segment(self, error: Exception, untrusted_for: float) -> None:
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
        gc, k = self.cfg.graph, self.n - 1
        good = self.estimate
        T, v, b = self._state_for_new_segment(k, good)
        own = {X(k), V(k)}
        kept = gtsam.NonlinearFactorGraph()
        for i in range(self.new_factors.size()):
            factor = self.new_factors.at(i)
            if factor is not None and set(factor.keys()) <= own:
                kept.add(factor)
        if k > self.segment_first:  # else the current segment is frame k alone: replaced
            closed = Segment(self.segment_first, self.graph, self._values_for(self.graph))
            self.segments.append(closed)
        self.segment_first = k
        self.has_gravity = False  # G(0) is the closed segment's; the next NG opens another
        values = gtsam.Values()
        values.insert(X(k), gtsam.Pose3(T))
        rot = gc.recovery_sigma_rot + gc.recovery_drift_rot * untrusted_for
        trans = gc.recovery_sigma_trans + gc.recovery_drift_trans * untrusted_for
        priors = gtsam.NonlinearFactorGraph()
        priors.add(gtsam.PriorFactorPose3(X(k), gtsam.Pose3(T), _diag(rot, trans)))
        if self.use_imu:
            j = len(self.bias_starts)  # a bias state of the new segment's own
            self.bias_of[k] = j
            self.bias_starts.append(self.stamps[k])
            self.bias_last.append(self.stamps[k])
            values.insert(V(k), v)
            values.insert(B(j), b)
            sigma = gtsam.noiseModel.Isotropic.Sigma(3, gc.recovery_sigma_vel)
            priors.add(gtsam.PriorFactorVector(V(k), v, sigma))
            priors.add(gtsam.PriorFactorConstantBias(B(j), b, self._bias_prior_noise()))
        for _ in range(priors.size()):
            self.stats.count("recovery_prior")
        self.stats.count("solver_recovery")
        self.initial = gtsam.Values(values)
        with_own = gtsam.NonlinearFactorGraph(priors)
        with_own.push_back(kept)
        solved = False
        for graph in (with_own, priors) if kept.size() else (priors,):
            try:
                self.online, estimate = self._solve(graph, values)
            except RuntimeError:
                continue
            self.graph, solved = graph, True
            self._set_whole(estimate)
            break
        if not solved:  # nothing solves: the frame keeps its prior values for now
            self.online, self.graph = self._session(), priors
            self._set_whole(gtsam.Values(values))
        self._unsolved = not solved
        self.recoveries.append(
            {"frame": k, "t": self.stamps[k], "error": describe(error), "solved": solved}
        )

    def _state_for_new_segment(self, k: int, good: gtsam.Values):
        """Pose, velocity and bias a new segment at frame k starts from (finite)."""
        T = None
        for values in (good, self.initial):
            if values.exists(X(k)):
                T = values.atPose3(X(k)).matrix()
                break
        if T is None or not np.all(np.isfinite(T)):
            T = self.pose(k - 1) if k > 0 else np.eye(4)
        if not self.use_imu:
            return T, None, None
        if good.exists(V(k)):
            v = np.asarray(good.atVector(V(k)))
        elif k > 0:
            v = self.velocity(k - 1)
        else:
            v = np.zeros(3)
        key = B(self.bias_of[k])
        if good.exists(key):
            b = good.atConstantBias(key)
        else:
            b = self.bias(k - 1) if k > 0 else gtsam.imuBias.ConstantBias()
        if not np.all(np.isfinite(v)):
            v = np.zeros(3)
        if not np.all(np.isfinite(b.vector())):
            b = gtsam.imuBias.ConstantBias()
        return T, v, b

    def _newest_keys(self) -> list[int]:
        k = self.n - 1
        return [X(k)] + ([V(k), B(self.bias_of[k])] if self.use_imu else [])

    def _stabilising(self, message: str) -> list:
        """Weak priors on the variable named in the solver's message, else the newest states."""
        estimate = self.estimate
        keys = [k for k in named_keys(message) if estimate.exists(k) or self.initial.exists(k)]
        return stabilising_priors(keys or self._newest_keys(), estimate, self.initial, self.cfg.imu)

    # -- reading ----------------------------------------------------------------------------
    def _closed(self, k: int) -> Segment | None:
        """The closed segment frame k belongs to (None: the current one)."""
        if k >= self.segment_first:
            return None
        i = bisect.bisect_right([s.first for s in self.segments], k) - 1
        return self.segments[max(i, 0)]

    def _current(self, key: int, kind: str):
        """One state's estimate (None when the solver has none), without computing all the
        others: the online window's newest, else the state frozen when it left the window,
        else the estimate kept or set last."""
        if self._stale and self.online.exists(key):
            return self.online.value(key, kind)
        for values in (self.online.frozen, self._estimate):
            if values.exists(key):
                return getattr(values, f"at{kind}")(key)
        return None

    def _state(self, k: int, key: int, kind: str):
        """State ``key`` of frame k: from its closed segment, else the current estimate, else
        its initial value (None when there is none)."""
        closed = self._closed(k)
        if closed is not None:
            return getattr(closed.values, f"at{kind}")(key) if closed.values.exists(key) else None
        current = self._current(key, kind)
        if current is None and self.initial.exists(key):
            current = getattr(self.initial, f"at{kind}")(key)
        return current

    def pose(self, k: int) -> np.ndarray:
        return self._state(k, X(k), "Pose3").matrix()

    def velocity(self, k: int) -> np.ndarray:
        current = self._state(k, V(k), "Vector") if self.use_imu else None
        return np.asarray(current) if current is not None else np.zeros(3)

    def bias(self, k: int) -> gtsam.imuBias.ConstantBias:
        """The bias state frame k uses."""
        if k >= len(self.bias_of):
            return gtsam.imuBias.ConstantBias()
        current = self._state(k, B(self.bias_of[k]), "ConstantBias")
        return current if current is not None else gtsam.imuBias.ConstantBias()

    def _parts(self) -> list[tuple[int, int, Segment]]:
        """Every segment with the frames it owns [first, end); the current one last."""
        current = Segment(self.segment_first, self.graph, self.estimate)
        parts = [*self.segments, current]
        ends = [s.first for s in parts[1:]] + [self.n]
        return [(s.first, end, s) for s, end in zip(parts, ends, strict=True)]

    def _lm_params(self) -> gtsam.LevenbergMarquardtParams:
        params = gtsam.LevenbergMarquardtParams()
        params.setMaxIterations(self.cfg.graph.batch_max_iterations)
        if self.cfg.graph.factorization == "qr":
            params.setLinearSolverType("MULTIFRONTAL_QR")
        return params

    def smooth(self) -> dict:
        """Batch Levenberg-Marquardt over each segment, started from its ISAM2 estimate.

        A segment whose batch pass fails numerically, or ends with a higher error or
        non-finite values than it started from, keeps its ISAM2 estimate (``info["fallback"]``
        says why). The results replace the estimates ``poses`` and ``covariances`` read.
        """
        t0 = time.perf_counter()
        info: dict = {"batch": False}
        parts = self._parts()
        if self.cfg.graph.batch_smoothing and self.n > 1:
            info = {"batch": True, "error_before": 0.0, "iterations": 0, "error_after": 0.0}
            fallbacks = []
            for i, (_, _, seg) in enumerate(parts):
                name = f"segment {i}: " if len(parts) > 1 else ""
                seg.values, why = self._smooth_segment(seg, info)
                if why:
                    fallbacks.append(name + why)
            if len(parts) > 1:
                info["segments"] = len(parts)
            if fallbacks:
                info["fallback"] = "; ".join(fallbacks)
        self.online = self._session()  # tracking has ended: the window is released
        self._set_whole(parts[-1][2].values)
        info["ms"] = (time.perf_counter() - t0) * 1e3
        return info

    def _smooth_segment(self, seg: Segment, info: dict) -> tuple[gtsam.Values, str]:
        """One segment's batch pass: (its values, why it kept its start, or "")."""
        start = seg.values
        if seg.graph.size() == 0:
            return start, ""
        before = float(seg.graph.error(start))
        info["error_before"] += before
        try:
            opt = gtsam.LevenbergMarquardtOptimizer(seg.graph, start, self._lm_params())
            result = opt.optimize()
            check_finite(result, list(result.keys()))
            after = float(seg.graph.error(result))
            info["iterations"] += int(opt.iterations())
        except RuntimeError as error:
            info["error_after"] += before
            return start, f"the batch pass failed ({describe(error)}); ISAM2 estimate kept"
        if not after <= before:
            info["error_after"] += before
            return start, "the batch pass raised the error; ISAM2 estimate kept"
        info["error_after"] += after
        return result, ""

    def poses(self, n: int | None = None) -> np.ndarray:
        """(n, 4, 4) poses of the first n frames (all by default), each from its segment."""
        n = self.n if n is None else n
        out = np.empty((n, 4, 4))
        for first, end, seg in self._parts():
            for k in range(first, min(end, n)):
                out[k] = seg.values.atPose3(X(k)).matrix()
        return out

    def covariances(self, n: int | None = None) -> tuple[np.ndarray, list[str]]:
        """(n, 6, 6) marginal pose covariances, gtsam order [rot, trans], body tangent, each
        segment on its own; a segment whose marginals cannot be computed is NaN, and the
        warnings say so. gtsam's ``Marginals`` (Cholesky) first; where its elimination calls
        the system indeterminate, from a QR-eliminated ISAM2 at the same estimate."""
        n = self.n if n is None else n
        cov = np.full((n, 6, 6), np.nan)
        warnings = []
        for first, end, seg in self._parts():
            frames = range(first, min(end, n))
            if not frames:
                continue
            try:
                cov[first : frames.stop] = _marginals(seg.graph, seg.values, frames)
            except RuntimeError as error:
                where = f" (frames {first}-{frames.stop - 1})" if self.segments else ""
                warnings.append(f"marginal covariances failed{where}: {describe(error)}")
        return cov, warnings

    def gravity(self) -> np.ndarray | None:
        for values in [self.estimate] + [s.values for s in reversed(self.segments)]:
            if values.exists(G(0)):
                return values.atPoint3(G(0))
        return None


def _marginals(graph: gtsam.NonlinearFactorGraph, values: gtsam.Values, frames: range):
    """Marginal pose covariances of ``frames``: Cholesky, else QR (see ``covariances``)."""
    try:
        marginals = gtsam.Marginals(graph, values)
        return np.stack([marginals.marginalCovariance(X(k)) for k in frames])
    except RuntimeError:
        params = gtsam.ISAM2Params()
        params.factorization = gtsam.ISAM2Params.Factorization.QR
        isam = gtsam.ISAM2(params)
        isam.update(graph, values)
        out = np.stack([isam.marginalCovariance(X(k)) for k in frames])
        if not np.all(np.isfinite(out)):
            raise RuntimeError("non-finite marginal covariance") from None
        return out
