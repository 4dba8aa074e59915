"""Tracking (Fig. 3, the loop): one pass over the bag from a placed first frame.

Per frame, in order: the front end's step (deskewed scan, relative pose), the prediction of the
pose (odometry, then the IMU), the registration against the prior map and its trust test
(``trust.py``), the new state with its odometry (when the front end agrees with the IMU) and
IMU factors, the stillness test (ZV/NM/NG), the map factor (when trusted), one ISAM2 update
(a numerical failure the graph recovers from by a new segment: the frames around it are not
certified), recovery when nothing has been trusted for a while (``relocaliser.py``), and the
back end's state fed back to the front end's deskew.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np

from paloc.core.arrays import FloatArray
from paloc.engine.diagnostics import Row, elapsed_ms, map_row
from paloc.engine.frame_clouds import FrameClouds
from paloc.engine.frames import Frame, FrameSource
from paloc.engine.graph import PalocGraph
from paloc.engine.inputs import Inputs
from paloc.engine.live import LiveTrajectory
from paloc.engine.prediction import Prediction, body_velocity, predict
from paloc.engine.quality import FrameTrust, observed_directions
from paloc.engine.relocaliser import Relocaliser
from paloc.engine.start import Start
from paloc.engine.tracking_recovery import (
    close_gap,
    relocalise_frame,
    solver_recovered,
    solver_warnings,
)
from paloc.engine.trust import LossMonitor, tangent
from paloc.engine.zupt import StopTracker

if TYPE_CHECKING:
    import gtsam

    from paloc.engine.frame_clouds import PendingCloud
    from paloc.engine.map_factor import MapMatch
    from paloc.engine.odometry import Odometry, OdometryStep
    from paloc.engine.trust import Assessment


@dataclass
class Track:
    """What a tracking pass leaves for smoothing, certification and the outputs."""

    graph: PalocGraph
    stamps: list[float] = field(default_factory=list)
    odo_poses: list[FloatArray] = field(default_factory=list)  # front end, odometry frame
    map_clouds: FrameClouds = field(default_factory=FrameClouds)  # per frame, for the map
    diag: list[Row] = field(default_factory=list)  # per scan, skipped ones too
    trust: list[FrameTrust] = field(default_factory=list)  # per frame
    warnings: list[str] = field(default_factory=list)
    # front-end restarts, relocalisations, solver failures the graph recovered from
    events: list[Row] = field(default_factory=list)

    @property
    def frames(self) -> int:
        return len(self.stamps)


# ``watch(tracker, k, frame) -> bool``: called after each frame's graph update; True ends the
# pass (a deferred start's relocalisation, or its time limit).
Watch = Callable[["Tracker", int, Frame], bool]


class Tracker:
    """One pass: the graph from ``start`` at the first usable frame, every later frame added.

    ``recover``: relocalise when no registration has been trusted for a while (off for a
    deferred start's passes, which have their own search). ``live``: the trajectory so far,
    for a viewer that follows the run (``live.LiveTrajectory``; it only reads the state).
    """

    def __init__(
        self,
        inputs: Inputs,
        start: Start,
        weak_directions: bool = True,
        watch: Watch | None = None,
        recover: bool = True,
        live: LiveTrajectory | None = None,
    ) -> None:
        from paloc.engine.imu_factor import preintegration_params
        from paloc.engine.map_factor import MapMatcher

        self.inputs = inputs
        self.cfg = cfg = inputs.cfg
        self.start = start
        self.watch = watch
        self.live = live
        # tracking a degenerate start keeps the free direction free: a weak measurement along
        # it would pull the track towards the map and bend the shift that places frame 0
        mcfg = cfg.map_factor
        if not weak_directions:
            mcfg = mcfg.model_copy(update={"weak_sigma": 0.0})
        self.matcher = MapMatcher(inputs.prior, mcfg, cfg.num_threads)
        self.graph = PalocGraph(cfg, use_imu=inputs.use_imu)
        self.pim_params = preintegration_params(cfg.imu) if inputs.use_imu else None
        self.stops = StopTracker(cfg.zupt.margin_frames)
        self.monitor = LossMonitor(cfg.tracking)
        self.relocalise = Relocaliser(inputs) if recover and cfg.tracking.recover else None
        self.track = Track(self.graph)
        self.rows_by_frame: dict[int, Row] = {}
        self.m_prev: MapMatch | None = None
        self.k = -1
        self.front_end_restarted = False  # the next step is in a new odometry frame
        self.odo_offset = np.eye(4)  # keeps the stored odometry poses continuous
        self.jump: FloatArray | None = None  # a search placed the last frame here: new segment
        self.segment_start = 0  # first frame of the current graph segment
        self.last_restart = -np.inf  # stamp of the last front-end restart
        self.recoveries_seen = 0  # the graph's solver recoveries handled so far
        self.solver_reason = ""  # why frames up to solver_flag_until are not certified
        self.solver_flag_until = -np.inf

    def run(
        self,
        progress: Callable[[int, int], None] | None = None,
        cancel: Callable[[], bool] | None = None,
    ) -> Track:
        source = FrameSource(self.inputs, progress, cancel)
        assert source.odometry is not None  # set by FrameSource
        self._odometry: Odometry = source.odometry
        self.track.diag = source.diag
        if self.live is not None:
            self.live.begin(self.inputs.total)
        for frame in source:
            if self.frame(frame):
                break
        self.track.map_clouds.settle(wait=True)  # before another pass uses the front end
        self.track.warnings = source.warnings + self.track.warnings + solver_warnings(self)
        return self.track

    # -- one frame ------------------------------------------------------------------------------
    def frame(self, f: Frame) -> bool:
        """Add frame ``f`` to the graph; True when the watcher ends the pass."""
        cfg, graph, track = self.cfg, self.graph, self.track
        stamp = f.scan.stamp
        odo_T = self._odometry_pose(f.step.T)
        p = self._first(stamp) if self.k < 0 else self._predict(odo_T, stamp)
        t_map = time.perf_counter()
        m = self.matcher.match(f.step.points, p.T) if cfg.map_factor.enabled else None
        ms_map = elapsed_ms(t_map)
        a = self.monitor.assess(m, p.T, stamp)
        t_graph = time.perf_counter()
        state = self._add_state(stamp, p, m) if track.stamps else {"stationary": ""}
        self.m_prev = m
        if a.trusted:
            assert m is not None and m.information is not None  # trusted: a registration
            graph.add_map_factor(self.k, m.T, m.information, robust_kernel=not a.reacquired)
        self.update_graph(stamp)
        ms_graph = elapsed_ms(t_graph)
        if self.watch is not None and self.watch(self, self.k, f):
            return True
        record = self._record(stamp, m, a)
        if a.reacquired:
            close_gap(self, a)
        search: dict[str, object] = {}
        if self.relocalise is not None and not a.trusted:
            search = relocalise_frame(self, f, stamp, record)
        self._restart_front_end_if_failed(stamp)
        self._feed_back(stamp)
        row = {
            "t": f"{stamp:.9f}", "points": f.valid, **p.columns(), **state,
            **(map_row(m) if m is not None else {"map_mode": "disabled"}), **search,
            "frame": self.k, "trust": int(record.trusted), "track_state": record.state,
            "trust_reason": record.reason, "ms_deskew_odom": round(f.ms_odometry, 2),
            "ms_map": round(ms_map, 2), "ms_graph": round(ms_graph, 2),
            "ms_total": round(elapsed_ms(f.started), 2),
        }  # fmt: skip
        self._store(stamp, row, odo_T, f.step)
        return False

    def _first(self, stamp: float) -> Prediction:
        """The first frame: placed where the start says."""
        self.k = 0
        self.graph.add_first(stamp, self.start.T, self.start.cov)
        return Prediction(self.start.T)

    def _predict(self, odo_T: FloatArray, stamp: float) -> Prediction:
        """Where this frame is expected: the IMU's prediction once the segment's velocity
        state has settled and where it is not saturated (a clipped vibration reads 5 m/s^2
        off: its predictions were 0.17, 0.32 and 0.42 m off in three frames, and the
        registrations refused), else the front end's step; after a search placed the run
        elsewhere (a new segment), the front end's step from where it was found."""
        graph, track = self.graph, self.track
        T_prev = graph.pose(self.k)
        delta = None if self.front_end_restarted else np.linalg.inv(track.odo_poses[-1]) @ odo_T
        pim = self._preintegrate(track.stamps[-1], stamp)
        flagged, clipped = self.inputs.imu_flagged(track.stamps[-1], stamp)
        settled = self.k - self.segment_start >= self.cfg.odometry.imu_prediction_after
        use = pim is not None and settled and not clipped
        T_imu = predict(graph, self.k, None, pim, 0) if use else None
        T_odom = T_prev @ delta if delta is not None else T_prev
        T_guess = T_imu if T_imu is not None else T_odom
        if self.jump is not None:
            T_guess = self.jump @ (delta if delta is not None else np.eye(4))
        return Prediction(T_guess, T_prev, T_imu, delta, pim, flagged)

    def _store(self, stamp: float, row: Row, odo_T: FloatArray, step: OdometryStep) -> None:
        """What the frame leaves: its diagnostics row, stamp, odometry pose, map share."""
        track = self.track
        track.diag.append(row)
        self.rows_by_frame[self.k] = row
        track.stamps.append(stamp)
        track.odo_poses.append(odo_T)
        track.map_clouds.append(self._map_cloud(step))
        if self.live is not None:
            self.live.add(stamp, self.graph.pose(self.k), track.trust)

    def _preintegrate(self, t0: float, t1: float) -> gtsam.PreintegratedImuMeasurements | None:
        if not self.inputs.use_imu:
            return None
        from paloc.engine.imu_factor import preintegrate

        assert self.pim_params is not None and self.inputs.imu is not None  # use_imu
        imu, bias, ic = self.inputs.imu, self.graph.bias(self.k), self.cfg.imu
        flagged = self.inputs.imu_outliers
        return preintegrate(self.pim_params, imu, t0, t1, bias, ic.max_gap, flagged, ic)

    def _odometry_pose(self, T: FloatArray) -> FloatArray:
        """The front end's pose in one continuous odometry frame across its restarts."""
        if self.front_end_restarted and self.track.odo_poses:
            self.odo_offset = self.track.odo_poses[-1] @ np.linalg.inv(T)
        T_continuous: FloatArray = self.odo_offset @ T
        return T_continuous

    def _add_state(self, stamp: float, p: Prediction, m: MapMatch | None) -> dict[str, object]:
        """The new state with its odometry (+IMU) link, and the stillness test's factors;
        the frame's diagnostics columns of both."""
        cfg, graph, track = self.cfg, self.graph, self.track
        dt = max(stamp - track.stamps[-1], 1e-3)
        free = m.free_directions if m is not None else None
        link, columns = self._odometry_link(stamp, p, free)
        pim, anchor = p.pim, None
        if self.jump is not None:
            tc = cfg.tracking
            sig = np.array([tc.reloc_sigma_rot] * 3 + [tc.reloc_sigma_trans] * 3)
            anchor, link, pim = np.diag(sig**2), None, None
        assert p.T_prev is not None  # a predicted frame, not the first
        v_guess = (p.T[:3, 3] - p.T_prev[:3, 3]) / dt
        if self.jump is not None:  # the bridge's velocity is as wrong as its pose
            step = p.delta[:3, 3] / dt if p.delta is not None else np.zeros(3)
            v_guess = self.jump[:3, :3] @ step
        extra = self._conditioning(m, free)
        self.k = graph.add_frame(stamp, p.T, link, v_guess, pim, extra, anchor)
        if self.jump is not None:
            self.jump = None
            self.segment_start = self.k
            self.stops = StopTracker(cfg.zupt.margin_frames)  # no NM across segments
            self.m_prev = None
        self.front_end_restarted = False
        return {**columns, **self._stillness(stamp, p, m)}

    def _conditioning(self, m: MapMatch | None, free: FloatArray | None) -> FloatArray | None:
        """The odometry's extra covariance where the scan's geometry is weak
        (``degeneracy.conditioning_covariance``)."""
        from paloc.engine.degeneracy import conditioning_covariance

        cfg = self.cfg
        if m is None or m.degeneracy is None or not cfg.map_factor.degeneracy:
            return None
        oc = cfg.odometry
        sigma = oc.sigma_degenerate if self.inputs.use_imu else 3 * oc.sigma_trans
        return conditioning_covariance(
            m.degeneracy, cfg.map_factor.char_length, oc.sigma_trans, oc.lambda_ref, sigma, free
        )

    def _odometry_link(
        self, stamp: float, p: Prediction, free: FloatArray | None
    ) -> tuple[FloatArray | None, dict[str, float]]:
        """The front end's step, unless it disagrees with the IMU's prediction while the run
        is anchored (then the IMU alone links the frame); and the check's columns."""
        anchored = self.monitor.untrusted_for(stamp) <= self.cfg.tracking.odometry_check_within
        if p.delta is None or p.T_imu is None or not anchored:
            return p.delta, {}
        assert p.T_prev is not None  # a step has a previous frame
        ok, dtrans, drot = self.monitor.check_odometry(tangent(p.T_prev @ p.delta, p.T_imu), free)
        columns = {"odometry_dtrans": round(dtrans, 4), "odometry_drot": round(drot, 5)}
        if ok:
            return p.delta, columns
        return None, {**columns, "odometry_rejected": 1}

    def _stillness(self, stamp: float, p: Prediction, m: MapMatch | None) -> dict[str, object]:
        """The stillness test of this frame, and ZV/NM/NG for the frame it releases (a frame
        ``zupt.margin_frames`` back, whose row says so now)."""
        from paloc.engine.zupt import detect, frame_motion

        cfg = self.cfg
        # the flagged samples stay out of the stillness statistics (and NG's mean)
        window = self.inputs.imu_window(self.track.stamps[-1], stamp)
        motion = frame_motion(m, self.m_prev, p.delta, cfg.map_factor.char_length, cfg.zupt)
        z = detect(cfg.zupt, window, *motion)
        columns: dict[str, object] = {
            "stationary": 0,
            "imu_still": "" if z.imu_still is None else int(z.imu_still),
        }
        for kk, zz in self.stops.push(self.k, z):
            self.graph.add_zupt(kk)
            self.graph.add_gravity(kk, zz.acc_mean)
            self.rows_by_frame.get(kk, columns)["stationary"] = 1
        return columns

    def _record(self, stamp: float, m: MapMatch | None, a: Assessment) -> FrameTrust:
        """What the certification needs of this frame: trust, state, check points, fit."""
        qc = self.cfg.quality
        pts = m.points if m is not None and m.points is not None else np.zeros((0, 3))
        sel = np.linspace(0, len(pts) - 1, min(len(pts), qc.check_points)).astype(np.int64)
        pts = pts[sel]
        online = float("nan")
        if a.trusted:  # the fit of these points at the registered pose
            assert m is not None and m.information is not None  # trusted: a registration
            online = self.inputs.prior.fit(pts @ m.T[:3, :3].T + m.T[:3, 3], qc.check_gate)
        record = FrameTrust(
            stamp, a.trusted, self.monitor.state, a.reason, a.failure, pts.astype(np.float32),
            online,
        )  # fmt: skip
        if stamp <= self.solver_flag_until:
            record.solver = self.solver_reason
        if a.trusted:
            assert m is not None and m.information is not None  # trusted: a registration
            record.registered = m.T
            record.observed = observed_directions(
                m.information, self.cfg.map_factor.char_length, qc.offset_sigma
            )
        self.track.trust.append(record)
        return record

    def update_graph(self, stamp: float) -> None:
        """The graph's update, and what follows when it had to start a new segment."""
        self.graph.update(self.monitor.untrusted_for(stamp))
        while self.recoveries_seen < len(self.graph.recoveries):
            solver_recovered(self, self.graph.recoveries[self.recoveries_seen])
            self.recoveries_seen += 1

    def _restart_front_end_if_failed(self, stamp: float) -> None:
        """A fresh front end after it disagreed with the IMU several frames in a row (at most
        every ``tracking.restart_every`` s: a new local map needs a few scans to settle)."""
        if not self.monitor.front_end_failed or self.monitor.odometry_failures == 0:
            return
        if stamp - self.last_restart < self.cfg.tracking.restart_every:
            return
        self.last_restart = stamp
        self._odometry.reset()
        self.monitor.front_end_restarted()
        self.front_end_restarted = True
        self.track.events.append({"frame": self.k, "t": stamp, "event": "front end restarted"})

    def _feed_back(self, stamp: float) -> None:
        """The back end's velocity (and IMU state) for the front end's next deskew."""
        graph, k, odo = self.graph, self.k, self._odometry
        use_imu = self.inputs.use_imu
        odo.set_velocity(body_velocity(graph, k, use_imu, self.track.stamps, stamp))
        if use_imu:
            R_k = graph.pose(k)[:3, :3]
            b = graph.bias(k)
            odo.set_imu_state(
                stamp,
                R_k.T @ graph.velocity(k),
                R_k.T @ np.array([0.0, 0.0, -self.cfg.imu.gravity]),
                b.accelerometer(),
                b.gyroscope(),
            )

    def _map_cloud(self, step: OdometryStep) -> np.ndarray | PendingCloud:
        """The frame's share of the assembled map (``frame_clouds.map_share``), computed by
        the front end's process when it has one."""
        oc = self.cfg.output
        if not oc.assemble_map or self.k % max(oc.map_every, 1):
            return np.zeros((0, 3), np.float32)
        return self._odometry.map_share(step, oc.map_voxel, oc.max_points_per_frame)
