"""Tracking (Fig. 3, the loop): one pass over the bag from a placed first frame.

Per frame, in order: the front end's step (deskewed scan, relative pose), the prediction of the
pose (odometry, then the IMU), the map factor against the prior map, the new state with its
odometry and IMU factors, the stillness test (ZV/NM/NG), the map factor, one ISAM2 update, and
the back end's state fed back to the front end's deskew.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from paloc.engine.diagnostics import map_row
from paloc.engine.frames import Frame, FrameSource
from paloc.engine.graph import PalocGraph
from paloc.engine.inputs import Inputs
from paloc.engine.start import Start


def predict(graph, k: int, T_odom: np.ndarray, pim, after: int) -> np.ndarray:
    """Pose of the next frame: the IMU prediction from state k once the velocity is settled.

    The odometry increment slides along directions the scan cannot observe (a corridor axis),
    up to a whole frame of motion; the map factor then starts its registration, and keeps its
    prediction along those directions, that far off. The preintegrated IMU is independent of
    the scan geometry. The first ``after`` frames use the odometry: the velocity state still
    carries its prior there.
    """
    if pim is None or k < after:
        return T_odom
    import gtsam

    state = gtsam.NavState(gtsam.Pose3(graph.pose(k)), graph.velocity(k))
    return pim.predict(state, graph.bias(k)).pose().matrix()


def body_velocity(graph, k: int, use_imu: bool, stamps: list[float], stamp: float):
    """Back-end velocity of frame k in its body frame (IMU state, else pose difference)."""
    if k < 1:
        return None
    R = graph.pose(k)[:3, :3]
    if use_imu:
        return R.T @ graph.velocity(k)
    dt = stamp - stamps[-1] if stamps else 0.0
    if dt <= 0:
        return None
    rel = np.linalg.inv(graph.pose(k - 1)) @ graph.pose(k)
    return rel[:3, 3] / dt


def _ms(t0: float) -> float:
    return (time.perf_counter() - t0) * 1e3


@dataclass
class Track:
    """What a tracking pass leaves for smoothing, certification and the outputs."""

    graph: PalocGraph
    stamps: list[float] = field(default_factory=list)
    odo_poses: list[np.ndarray] = field(default_factory=list)  # front end, odometry frame
    map_clouds: list[np.ndarray] = field(default_factory=list)  # per frame, for the map
    diag: list[dict] = field(default_factory=list)  # one row per scan, skipped ones included
    warnings: list[str] = field(default_factory=list)

    @property
    def frames(self) -> int:
        return len(self.stamps)


# ``watch(tracker, k, frame) -> bool``: called after each frame's graph update; True ends the
# pass (a deferred start's relocalisation, or its time limit).
Watch = Callable[["Tracker", int, Frame], bool]


class Tracker:
    """One pass: the graph from ``start`` at the first usable frame, every later frame added."""

    def __init__(
        self,
        inputs: Inputs,
        start: Start,
        weak_directions: bool = True,
        watch: Watch | None = None,
    ):
        from paloc.engine.imu_factor import preintegration_params
        from paloc.engine.map_factor import MapMatcher
        from paloc.engine.zupt import StopTracker

        self.inputs = inputs
        self.cfg = cfg = inputs.cfg
        self.start = start
        self.watch = watch
        # tracking a degenerate start keeps the free direction free: a weak measurement along
        # it would pull the track towards the map and bend the shift that places frame 0
        mcfg = cfg.map_factor
        if not weak_directions:
            mcfg = mcfg.model_copy(update={"weak_sigma": 0.0})
        self.matcher = MapMatcher(inputs.prior, mcfg, cfg.num_threads)
        self.graph = PalocGraph(cfg, use_imu=inputs.use_imu)
        self.pim_params = preintegration_params(cfg.imu) if inputs.use_imu else None
        self.stops = StopTracker(cfg.zupt.margin_frames)
        self.track = Track(self.graph)
        self.rows_by_frame: dict[int, dict] = {}
        self.m_prev = None
        self.k = -1

    def run(self, progress=None, cancel=None) -> Track:
        source = FrameSource(self.inputs, progress, cancel)
        self._odometry = source.odometry
        self.track.diag = source.diag
        for frame in source:
            if self.frame(frame):
                break
        self.track.warnings = source.warnings + self.track.warnings
        return self.track

    # -- one frame ------------------------------------------------------------------------------
    def frame(self, f: Frame) -> bool:
        """Add frame ``f`` to the graph; True when the watcher ends the pass."""
        cfg, graph, track = self.cfg, self.graph, self.track
        step, stamp = f.step, f.scan.stamp
        row: dict = {"t": f"{stamp:.9f}", "points": f.valid}
        if self.k < 0:
            self.k = 0
            graph.add_first(stamp, self.start.T, self.start.cov)
            T_guess, delta, pim, T_prev = self.start.T, None, None, None
            row["stationary"] = ""
        else:
            delta = np.linalg.inv(track.odo_poses[-1]) @ step.T
            T_prev = graph.pose(self.k)
            pim = None
            if self.inputs.use_imu:
                from paloc.engine.imu_factor import preintegrate

                pim = preintegrate(
                    self.pim_params, self.inputs.imu, track.stamps[-1], stamp, graph.bias(self.k)
                )
            T_guess = predict(graph, self.k, T_prev @ delta, pim, cfg.odometry.imu_prediction_after)
        t_map = time.perf_counter()
        m = self.matcher.match(step.points, T_guess) if cfg.map_factor.enabled else None
        ms_map = _ms(t_map)
        t_graph = time.perf_counter()
        if track.stamps:  # not the first frame
            self._add_state(stamp, T_guess, T_prev, delta, pim, m, row)
        self.m_prev = m
        if m is not None:
            if m.mode != "skipped":
                graph.add_map_factor(self.k, m.T, m.information)
            row.update(map_row(m))
        else:
            row["map_mode"] = "disabled"
        graph.update()
        ms_graph = _ms(t_graph)
        if self.watch is not None and self.watch(self, self.k, f):
            return True
        self._feed_back(stamp)
        row.update(
            frame=self.k,
            ms_deskew_odom=round(f.ms_odometry, 2),
            ms_map=round(ms_map, 2),
            ms_graph=round(ms_graph, 2),
            ms_total=round(_ms(f.started), 2),
        )
        track.diag.append(row)
        self.rows_by_frame[self.k] = row
        track.stamps.append(stamp)
        track.odo_poses.append(step.T)
        track.map_clouds.append(self._map_cloud(step.points))
        return False

    def _add_state(self, stamp, T_guess, T_prev, delta, pim, m, row: dict) -> None:
        """The new state with its odometry (+IMU) link, and the stillness test's factors."""
        from paloc.engine.degeneracy import conditioning_covariance
        from paloc.engine.zupt import detect, frame_motion

        cfg, graph, track = self.cfg, self.graph, self.track
        dt = max(stamp - track.stamps[-1], 1e-3)
        v_guess = (T_guess[:3, 3] - T_prev[:3, 3]) / dt
        free = m.free_directions if m is not None else None
        extra = None
        if m is not None and m.degeneracy is not None and cfg.map_factor.degeneracy:
            oc = cfg.odometry
            extra = conditioning_covariance(
                m.degeneracy,
                cfg.map_factor.char_length,
                oc.sigma_trans,
                oc.lambda_ref,
                oc.sigma_degenerate if self.inputs.use_imu else 3 * oc.sigma_trans,
                free,
            )
        self.k = graph.add_frame(stamp, T_guess, delta, v_guess, pim, extra)
        imu = self.inputs.imu
        window = imu.window(track.stamps[-1], stamp) if imu is not None else None
        motion = frame_motion(m, self.m_prev, delta, cfg.map_factor.char_length, cfg.zupt)
        z = detect(cfg.zupt, window, *motion)
        row["stationary"] = 0
        for kk, zz in self.stops.push(self.k, z):
            graph.add_zupt(kk, zz.acc_mean)
            self.rows_by_frame.get(kk, row)["stationary"] = 1
        row["imu_still"] = "" if z.imu_still is None else int(z.imu_still)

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

    def _map_cloud(self, points: np.ndarray) -> np.ndarray:
        """The frame's share of the assembled map (float32, capped: bounded memory)."""
        import small_gicp

        oc = self.cfg.output
        if not oc.assemble_map or self.k % max(oc.map_every, 1):
            return np.zeros((0, 3), np.float32)
        cloud = small_gicp.voxelgrid_sampling(points, oc.map_voxel)
        kept = np.asarray(cloud.points())[:, :3].astype(np.float32)
        if len(kept) > oc.max_points_per_frame:
            kept = kept[np.linspace(0, len(kept) - 1, oc.max_points_per_frame).astype(np.int64)]
        return kept
