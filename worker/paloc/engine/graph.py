"""The PALoc factor graph (Fig. 2): one state per LiDAR frame, ISAM2 online, LM batch at the end.

States: X(k) body pose in the map frame; with an IMU also V(k) velocity and B(j) biases, one
per ``imu.bias_interval`` seconds; one gravity direction G(0) shared by all NG factors.
Factors: prior on X(0) from the initial alignment, LO (BetweenFactorPose3), IM (ImuFactor on
the bias of the interval, plus a bias random-walk link between intervals), ZV (V(k) = 0), NM
(identity between X(k-1), X(k)), NG (gravity_factor), DM (robust Gaussian prior from
map_factor).
Every factor is also kept in ``self.graph`` so the batch pass sees the whole problem. A solve
that fails numerically is stabilised and solved again (``solver_failures``).
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import gtsam
import numpy as np
from gtsam.symbol_shorthand import B, G, V, X

from paloc.engine.config import EngineConfig
from paloc.engine.gravity_factor import make_gravity_factor
from paloc.engine.imu_factor import bias_link_sigmas
from paloc.engine.solver_failures import (
    check_finite,
    named_keys,
    stabilising_priors,
    typed_value,
    unsolvable,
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


KEEP_EVERY = 50  # frames between full estimates kept for a restart


class PalocGraph:
    def __init__(self, cfg: EngineConfig, use_imu: bool):
        self.cfg = cfg
        self.use_imu = use_imu
        params = gtsam.ISAM2Params()
        params.setRelinearizeThreshold(cfg.graph.relinearize_threshold)
        params.relinearizeSkip = cfg.graph.relinearize_skip
        self.isam = gtsam.ISAM2(params)
        self.graph = gtsam.NonlinearFactorGraph()
        self.initial = gtsam.Values()
        self.new_factors = gtsam.NonlinearFactorGraph()
        self.new_values = gtsam.Values()
        self._estimate = gtsam.Values()
        self._stale = False  # ISAM2 holds a newer solution than _estimate
        self._since_kept: list[gtsam.Values] = []  # each good update's newest states
        self.n = 0
        self.stamps: list[float] = []
        self.has_gravity = False
        self.stats = GraphStats()
        self.bias_of: list[int] = []  # frame k -> index j of its bias state B(j)
        self.bias_starts: list[float] = []  # stamp at which B(j) begins

    # -- building ---------------------------------------------------------------------------
    def _add(self, name: str, factor) -> None:
        self.new_factors.add(factor)
        self.graph.add(factor)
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
            self._add(
                "prior",
                gtsam.PriorFactorVector(
                    V(0), np.zeros(3), gtsam.noiseModel.Isotropic.Sigma(3, 1.0)
                ),
            )
            ic = self.cfg.imu
            bias_sig = np.array([ic.bias_prior_acc] * 3 + [ic.bias_prior_gyr] * 3)
            self._add(
                "prior",
                gtsam.PriorFactorConstantBias(
                    B(0), gtsam.imuBias.ConstantBias(), gtsam.noiseModel.Diagonal.Sigmas(bias_sig)
                ),
            )
        self.stamps.append(stamp)
        self.n = 1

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
            return
        self._insert(B(j + 1), self.bias(k - 1))
        noise = gtsam.noiseModel.Diagonal.Sigmas(bias_link_sigmas(self.cfg.imu, seconds))
        zero = gtsam.imuBias.ConstantBias()
        self._add("bias_walk", gtsam.BetweenFactorConstantBias(B(j), B(j + 1), zero, noise))
        self.bias_of.append(j + 1)
        self.bias_starts.append(stamp)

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
        if k > 0:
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
    def update(self) -> None:
        """One ISAM2 update with this frame's factors; a numerical failure (an indeterminate
        or non-finite system) is stabilised and solved again from scratch (``_restart``)."""
        t0 = time.perf_counter()
        try:
            self.isam.update(self.new_factors, self.new_values)
            newest = self._newest_estimate()
            check_finite(newest, self._newest_keys())
            self._stale = True
            self._since_kept.append(newest)
            if len(self._since_kept) >= KEEP_EVERY:
                self.estimate  # noqa: B018 - the good estimate a restart would start from
        except RuntimeError as error:
            self.estimate = self._last_good()
            self.estimate = self._restart(error)
        self.new_factors = gtsam.NonlinearFactorGraph()
        self.new_values = gtsam.Values()
        self.stats.isam_ms.append((time.perf_counter() - t0) * 1e3)

    @property
    def estimate(self) -> gtsam.Values:
        """Every state's current estimate. Computed on demand: the whole of it costs time in
        the number of frames, and per frame only the newest states are read (``pose``,
        ``velocity``, ``bias`` ask ISAM2 for one key each, the same numbers bit for bit).
        Kept every ``KEEP_EVERY`` frames: after a failed update, the solver restarts from
        the last kept estimate and the initial values of the frames since."""
        if self._stale:
            self._estimate = self.isam.calculateEstimate()
            self._stale = False
            self._since_kept = []
        return self._estimate

    @estimate.setter
    def estimate(self, values: gtsam.Values) -> None:
        self._estimate, self._stale, self._since_kept = values, False, []

    def _last_good(self) -> gtsam.Values:
        """After a failed update ISAM2 may hold half of it: the last full estimate kept, with
        each later frame's states as they were estimated when that frame was the newest."""
        values = gtsam.Values(self._estimate)
        for newest in self._since_kept:
            for key in newest.keys():  # noqa: SIM118 - gtsam.Values does not iterate
                if values.exists(key):
                    values.update(key, typed_value(newest, key))
                else:
                    values.insert(key, typed_value(newest, key))
        return values

    def _newest_estimate(self) -> gtsam.Values:
        """The newest states' estimate, key by key (what ``check_finite`` looks at)."""
        values = gtsam.Values()
        for key in self._newest_keys():
            if not self.isam.valueExists(key):
                continue
            char = chr(gtsam.Symbol(key).chr())
            if char == "x":
                values.insert(key, self.isam.calculateEstimatePose3(key))
            elif char == "b":
                values.insert(key, self.isam.calculateEstimateConstantBias(key))
            else:
                values.insert(key, self.isam.calculateEstimateVector(key))
        return values

    def _current(self, key: int, kind: str):
        """One state's estimate (None when the solver has none): from ISAM2 without computing
        all the others while they are not needed."""
        if not self._stale:
            if not self._estimate.exists(key):
                return None
            return getattr(self._estimate, f"at{kind}")(key)
        if not self.isam.valueExists(key):
            return None
        return getattr(self.isam, f"calculateEstimate{kind}")(key)

    def _restart(self, error: Exception, attempts: int = 3) -> gtsam.Values:
        """A fresh ISAM2 over the whole graph from the last good estimate, after a weak prior
        on the variable the solver could not determine (or on the newest states).

        A velocity or bias that only a missing or degenerate factor would have fixed makes
        the system indeterminate; a weak prior (1 m/s, the bias prior, 1 m / 1 rad) fixes it
        without moving a determined state measurably. Raises ``SolverError`` when that does
        not help.
        """
        for _ in range(attempts):
            self.stats.count("solver_restart")
            self._stabilise(str(error))
            values = gtsam.Values(self.estimate)
            for key in self.initial.keys():  # noqa: SIM118 - gtsam.Values does not iterate
                if not values.exists(key):
                    values.insert(key, typed_value(self.initial, key))
            params = gtsam.ISAM2Params()
            params.setRelinearizeThreshold(self.cfg.graph.relinearize_threshold)
            params.relinearizeSkip = self.cfg.graph.relinearize_skip
            isam = gtsam.ISAM2(params)
            try:
                isam.update(self.graph, values)
                estimate = isam.calculateEstimate()
                check_finite(estimate, list(estimate.keys()))
            except RuntimeError as again:
                error = again
                continue
            self.isam = isam
            return estimate
        raise unsolvable(error, self.n - 1)

    def _newest_keys(self) -> list[int]:
        k = self.n - 1
        return [X(k)] + ([V(k), B(self.bias_of[k])] if self.use_imu else [])

    def _stabilise(self, message: str) -> None:
        """Weak priors on the variable named in the solver's message, else the newest states."""
        keys = [k for k in named_keys(message) if self.estimate.exists(k) or self.initial.exists(k)]
        for factor in stabilising_priors(
            keys or self._newest_keys(), self.estimate, self.initial, self.cfg.imu
        ):
            self.graph.add(factor)
            self.stats.count("stabilising_prior")

    def pose(self, k: int) -> np.ndarray:
        current = self._current(X(k), "Pose3")
        return (current if current is not None else self.initial.atPose3(X(k))).matrix()

    def velocity(self, k: int) -> np.ndarray:
        current = self._current(V(k), "Vector") if self.use_imu else None
        return np.asarray(current) if current is not None else np.zeros(3)

    def bias(self, k: int) -> gtsam.imuBias.ConstantBias:
        """The bias state frame k uses."""
        if k >= len(self.bias_of):
            return gtsam.imuBias.ConstantBias()
        key = B(self.bias_of[k])
        current = self._current(key, "ConstantBias")
        return current if current is not None else self.initial.atConstantBias(key)

    def smooth(self) -> tuple[gtsam.Values, dict]:
        """Batch Levenberg-Marquardt over the whole graph, started from the ISAM2 estimate.

        If the batch pass fails numerically, or ends with a higher error or non-finite values
        than it started from, the ISAM2 estimate is kept (``info["fallback"]`` says why).
        """
        t0 = time.perf_counter()
        start = self.estimate
        info: dict = {"batch": False}
        result = start
        if self.cfg.graph.batch_smoothing and self.n > 1:
            params = gtsam.LevenbergMarquardtParams()
            params.setMaxIterations(self.cfg.graph.batch_max_iterations)
            before = float(self.graph.error(start))
            info = {"batch": True, "error_before": before}
            try:
                opt = gtsam.LevenbergMarquardtOptimizer(self.graph, start, params)
                result = opt.optimize()
                check_finite(result, list(result.keys()))
                info["iterations"] = int(opt.iterations())
                info["error_after"] = float(self.graph.error(result))
                if not info["error_after"] <= before:
                    info["fallback"] = "the batch pass raised the error; ISAM2 estimate kept"
                    result = start
            except RuntimeError as error:
                line = str(error).strip().splitlines()[0] if str(error).strip() else "failed"
                info["fallback"] = f"the batch pass failed ({line}); ISAM2 estimate kept"
                result = start
        info["ms"] = (time.perf_counter() - t0) * 1e3
        self.estimate = result
        return result, info

    def poses(self, values: gtsam.Values | None = None, n: int | None = None) -> np.ndarray:
        """(n, 4, 4) poses of the first n frames (all by default)."""
        values = values or self.estimate
        n = self.n if n is None else n
        return np.stack([values.atPose3(X(k)).matrix() for k in range(n)])

    def covariances(self, values: gtsam.Values | None = None, n: int | None = None) -> np.ndarray:
        """(n, 6, 6) marginal pose covariances, gtsam order [rot, trans], body tangent."""
        values = values or self.estimate
        marginals = gtsam.Marginals(self.graph, values)
        n = self.n if n is None else n
        return np.stack([marginals.marginalCovariance(X(k)) for k in range(n)])

    def gravity(self) -> np.ndarray | None:
        return (
            self.estimate.atPoint3(G(0))
            if self.has_gravity and self.estimate.exists(G(0))
            else None
        )
