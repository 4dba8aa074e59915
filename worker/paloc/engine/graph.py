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
(``graph_recovery``); when that does not help, the graph closes the current *segment* there
and starts a new one at the newest frame, from its last good state under weak priors: the
run goes on, and the batch pass and the marginals treat each segment on its own
(``segments``).
"""

from __future__ import annotations

import bisect
import time
from dataclasses import dataclass, field
from typing import Any

import gtsam
import numpy as np
from gtsam.symbol_shorthand import B, G, V, X

from paloc.core.arrays import FloatArray
from paloc.engine.config import EngineConfig
from paloc.engine.graph_recovery import new_segment, restart
from paloc.engine.gravity_factor import make_gravity_factor
from paloc.engine.imu_factor import bias_link_sigmas
from paloc.engine.noise_models import diagonal, odometry_covariance, robust
from paloc.engine.online_solver import OnlineSolver, solve_fresh
from paloc.engine.segments import Segment, covariances, isam2_params, smooth_segments
from paloc.engine.solver_failures import check_finite, typed_value


@dataclass
class GraphStats:
    factors: dict[str, int] = field(default_factory=dict)
    isam_ms: list[float] = field(default_factory=list)

    def count(self, name: str) -> None:
        self.factors[name] = self.factors.get(name, 0) + 1


class PalocGraph:
    def __init__(self, cfg: EngineConfig, use_imu: bool):
        self.cfg = cfg
        self.use_imu = use_imu
        self.online = self.new_session()
        self.graph = gtsam.NonlinearFactorGraph()  # the current segment's solved factors
        self.initial = gtsam.Values()  # the current segment's initial values
        self.new_factors = gtsam.NonlinearFactorGraph()
        self.new_values = gtsam.Values()
        self.unsolved = False  # ISAM2 holds nothing of the current segment
        self.segments: list[Segment] = []  # the closed ones, oldest first
        self.segment_first = 0  # first frame of the current segment
        # numerical failures that started a new segment: frame, t, error, solved
        self.recoveries: list[dict[str, Any]] = []
        self.n = 0
        self.stamps: list[float] = []
        self.has_gravity = False
        self.stats = GraphStats()
        self.bias_of: list[int] = []  # frame k -> index j of its bias state B(j)
        self.bias_starts: list[float] = []  # stamp at which B(j) begins
        self.bias_last: list[float] = []  # stamp of the last frame B(j) serves

    def new_session(self) -> OnlineSolver:
        return OnlineSolver(isam2_params(self.cfg.graph), self.cfg.graph.lag_seconds)

    def _timestamps(self, values: gtsam.Values) -> dict[int, float]:
        """When each state of ``values`` was last measured (the online window keeps a state
        until its stamp is ``graph.lag_seconds`` old): a frame's pose and velocity at the
        frame, a bias at the last frame it serves, gravity (shared) at the newest frame;
        the newest bias and gravity are refreshed at each update."""
        newest = self.stamps[-1]
        out: dict[int, float] = {}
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
    def _add(self, name: str, factor: gtsam.NonlinearFactor) -> None:
        self.new_factors.add(factor)
        self.stats.count(name)

    def _insert(
        self, key: int, value: gtsam.Pose3 | gtsam.imuBias.ConstantBias | FloatArray
    ) -> None:
        self.new_values.insert(key, value)
        self.initial.insert(key, value)

    def add_first(self, stamp: float, T0: FloatArray, cov0: FloatArray | None = None) -> None:
        g = self.cfg.graph
        noise = (
            gtsam.noiseModel.Gaussian.Covariance(cov0)
            if cov0 is not None
            else diagonal(g.prior_sigma_rot, g.prior_sigma_trans)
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
                    B(0), gtsam.imuBias.ConstantBias(), self.bias_prior_noise()
                ),
            )
        self.stamps.append(stamp)
        self.n = 1

    def bias_prior_noise(self) -> gtsam.noiseModel.Diagonal:
        ic = self.cfg.imu
        return gtsam.noiseModel.Diagonal.Sigmas(
            np.array([ic.bias_prior_acc] * 3 + [ic.bias_prior_gyr] * 3)
        )

    def add_frame(
        self,
        stamp: float,
        T_guess: FloatArray,
        odom_delta: FloatArray | None,
        velocity_guess: FloatArray,
        pim: gtsam.PreintegratedImuMeasurements | None = None,
        extra_cov: FloatArray | None = None,
        anchor: FloatArray | None = None,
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
                noise = diagonal(self.cfg.odometry.sigma_rot, self.cfg.odometry.sigma_trans)
            self._add(
                "odometry",
                gtsam.BetweenFactorPose3(X(k - 1), X(k), gtsam.Pose3(odom_delta), noise),
            )
        elif pim is None or not self.use_imu:  # nothing links the frame: hold it loosely
            self._add(
                "pose_hold", gtsam.PriorFactorPose3(X(k), gtsam.Pose3(T_guess), diagonal(1.0, 1.0))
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
        self, k: int, T_meas: FloatArray, information: FloatArray, robust_kernel: bool = True
    ) -> None:
        """DM at frame k. ``robust_kernel`` False for a registration re-acquired after a gap:
        the bridged chain has drifted, and the factor-level kernel would reject the very
        correction that brings it back."""
        mc = self.cfg.map_factor
        base = gtsam.noiseModel.Gaussian.Information(information)
        noise = robust(mc.robust, mc.robust_k, base) if robust_kernel else base
        self._add("map", gtsam.PriorFactorPose3(X(k), gtsam.Pose3(T_meas), noise))

    def add_zupt(self, k: int) -> None:
        """ZV + NM for frame k (stationary since k-1)."""
        zc = self.cfg.zupt
        if self.use_imu:
            sigma = gtsam.noiseModel.Isotropic.Sigma(3, zc.sigma_vel)
            self._add("zv", gtsam.PriorFactorVector(V(k), np.zeros(3), sigma))
        if k > self.segment_first:
            noise = diagonal(zc.sigma_nm_rot, zc.sigma_nm_trans)
            self._add("nm", gtsam.BetweenFactorPose3(X(k - 1), X(k), gtsam.Pose3(), noise))

    def add_gravity(self, k: int, acc_mean: FloatArray | None) -> None:
        """NG for a still frame k whose accelerometer mean is known (``zupt.gravity``)."""
        zc = self.cfg.zupt
        if not zc.gravity or acc_mean is None:
            return
        if self.use_imu:
            # NG wants the direction of gravity; the raw mean also holds the accelerometer bias
            # (10 mg tilts it by 10 mrad), which the IMU factor is estimating anyway
            acc_mean = self.bias(k).correctAccelerometer(np.asarray(acc_mean, float))
        if np.linalg.norm(acc_mean) <= 1.0:
            return
        if not self.has_gravity:
            down = np.array([0.0, 0.0, -1.0])
            self._insert(G(0), down)
            sigma = gtsam.noiseModel.Isotropic.Sigma(3, zc.gravity_prior_sigma)
            self._add("prior", gtsam.PriorFactorPoint3(G(0), down, sigma))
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
            if self.unsolved:  # nothing to update: the segment is solved from scratch
                raise RuntimeError("the segment has no solution yet")
            self.online.update(self.new_factors, self.new_values, self._timestamps(self.new_values))
            newest = self.online.newest(self.newest_keys())
            check_finite(newest, self.newest_keys())
            self.graph.push_back(self.new_factors)
            self.online.solved(newest)
        except RuntimeError as error:
            self.online.set_whole(self.online.last_good())
            failure = restart(self, error)
            if failure is not None:
                new_segment(self, failure, untrusted_for)
        self.new_factors = gtsam.NonlinearFactorGraph()
        self.new_values = gtsam.Values()
        self.stats.isam_ms.append((time.perf_counter() - t0) * 1e3)

    @property
    def estimate(self) -> gtsam.Values:
        """Every state of the current segment (``OnlineSolver.whole``)."""
        return self.online.whole()

    def values_for(self, graph: gtsam.NonlinearFactorGraph) -> gtsam.Values:
        """Every state ``graph`` holds: the current estimate, else its initial value."""
        values, estimate = gtsam.Values(), self.estimate
        for key in graph.keyVector():
            source = estimate if estimate.exists(key) else self.initial
            values.insert(key, typed_value(source, key))
        return values

    def solve(
        self, graph: gtsam.NonlinearFactorGraph, values: gtsam.Values
    ) -> tuple[OnlineSolver, gtsam.Values]:
        """A fresh online solver over ``graph`` from ``values``: (solver, estimate of every
        state); raises on failure."""
        gc = self.cfg.graph
        return solve_fresh(
            isam2_params(gc), gc.lag_seconds, graph, values, self._timestamps(values)
        )

    def newest_keys(self) -> list[int]:
        k = self.n - 1
        return [X(k)] + ([V(k), B(self.bias_of[k])] if self.use_imu else [])

    # -- reading ----------------------------------------------------------------------------
    def _closed(self, k: int) -> Segment | None:
        """The closed segment frame k belongs to (None: the current one)."""
        if k >= self.segment_first:
            return None
        i = bisect.bisect_right([s.first for s in self.segments], k) - 1
        return self.segments[max(i, 0)]

    def _state(self, k: int, key: int, kind: str) -> Any:
        """State ``key`` of frame k: from its closed segment, else the current estimate, else
        its initial value (None when there is none)."""
        closed = self._closed(k)
        if closed is not None:
            return getattr(closed.values, f"at{kind}")(key) if closed.values.exists(key) else None
        current = self.online.read(key, kind)
        if current is None and self.initial.exists(key):
            current = getattr(self.initial, f"at{kind}")(key)
        return current

    def pose(self, k: int) -> FloatArray:
        T: FloatArray = self._state(k, X(k), "Pose3").matrix()
        return T

    def velocity(self, k: int) -> FloatArray:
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

    def smooth(self) -> dict[str, Any]:
        """Batch Levenberg-Marquardt over each segment, started from its ISAM2 estimate.

        A segment whose batch pass fails numerically, or ends with a higher error or
        non-finite values than it started from, keeps its ISAM2 estimate (``info["fallback"]``
        says why). The results replace the estimates ``poses`` and ``covariances`` read.
        """
        t0 = time.perf_counter()
        info: dict[str, Any] = {"batch": False}
        parts = self._parts()
        if self.cfg.graph.batch_smoothing and self.n > 1:
            info = smooth_segments([seg for _, _, seg in parts], self.cfg.graph)
        self.online = self.new_session()  # tracking has ended: the window is released
        self.online.set_whole(parts[-1][2].values)
        info["ms"] = (time.perf_counter() - t0) * 1e3
        return info

    def poses(self, n: int | None = None) -> FloatArray:
        """(n, 4, 4) poses of the first n frames (all by default), each from its segment."""
        n = self.n if n is None else n
        out = np.empty((n, 4, 4))
        for first, end, seg in self._parts():
            for k in range(first, min(end, n)):
                out[k] = seg.values.atPose3(X(k)).matrix()
        return out

    def covariances(self, n: int | None = None) -> tuple[FloatArray, list[str]]:
        """(n, 6, 6) marginal pose covariances of the first n frames (``segments``)."""
        return covariances(self._parts(), self.n if n is None else n, self.cfg.graph)

    def gravity(self) -> FloatArray | None:
        for values in [self.estimate] + [s.values for s in reversed(self.segments)]:
            if values.exists(G(0)):
                return values.atPoint3(G(0))
        return None
