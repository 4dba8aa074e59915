"""PALoc end to end (Fig. 3): reader -> odometry (deskew) -> initialisation -> map factor ->
graph (LO, IM, ZV/NM, NG, DM) -> batch smoothing -> outputs.

``run`` is the one entry point for the CLI and the worker service: it takes a progress
callback ``progress(done, total)`` and a cancel check ``cancel() -> bool`` polled every frame.
"""

from __future__ import annotations

import json
import logging
import resource
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from paloc.engine.config import EngineConfig, load_config
from paloc.errors import ConfigError, InputFileError, PalocError

log = logging.getLogger(__name__)


class RunCancelledError(PalocError):
    """The caller's cancel check returned True."""


# A degenerate start is retried every this many frames, once the estimate has moved this far.
RELOCALISE_EVERY = 10
RELOCALISE_MOVED = 0.5  # m


@dataclass
class _Probe:
    """Tracking from a candidate start until a later scan can place the run in the map."""

    start: object  # the DegenerateStartError of the first scan
    until: float  # bag time after which it gives up
    last_try: np.ndarray | None = None
    tracked: float = 0.0  # s of the bag tracked so far


class _Relocalised(Exception):  # noqa: N818 - control flow, never leaves this module
    def __init__(self, T0: np.ndarray, info: dict):
        self.T0 = T0
        self.info = info


@dataclass
class RunResult:
    out_dir: Path
    frames: int
    stamps: np.ndarray
    poses: np.ndarray
    odometry: np.ndarray
    diagnostics: list[dict]
    run_info: dict
    warnings: list[str] = field(default_factory=list)


def _extrinsic(cfg: EngineConfig, bag: Path) -> tuple[np.ndarray, str]:
    """LiDAR->IMU transform: config, else metadata.json next to the bag, else identity."""
    if cfg.input.T_imu_lidar is not None:
        T = np.asarray(cfg.input.T_imu_lidar, dtype=float)
        if T.shape != (4, 4):
            raise ConfigError("input.T_imu_lidar", f"must be 4x4, got shape {T.shape}")
        return T, "config"
    meta = bag.parent / "metadata.json"
    if meta.is_file():
        try:
            data = json.loads(meta.read_text())
        except (OSError, json.JSONDecodeError) as error:
            raise InputFileError(meta, f"not valid JSON ({error})") from error
        if "T_imu_lidar" in data:
            return np.asarray(data["T_imu_lidar"], dtype=float).reshape(4, 4), str(meta)
    return np.eye(4), "identity (none given)"


# A map-factor direction whose information is below this share of its strongest (rotation
# scaled by char_length) is too weak for the stillness test.
STILL_WEAK_RATIO = 0.1


def _weak_directions(m, char_length: float) -> np.ndarray:
    """(6, d) tangent directions the map factor measures poorly (or not at all)."""
    scale = np.array([char_length] * 3 + [1.0] * 3)  # rotation in metres
    lam, U = np.linalg.eigh(m.information / np.outer(scale, scale))
    return U[:, lam < STILL_WEAK_RATIO * lam.max()] / scale[:, None]


def _frame_motion(m, m_prev, odom_delta: np.ndarray, char_length: float):
    """Relative pose since the previous frame for the stillness test, and the tangent
    directions (6, d) to leave out of it: the map factor's where both frames have one
    (directions weak in either frame left out), else the front end's (this frame's free ones).

    Standing still in a corridor, KISS-ICP's frame-to-frame pose jitters by up to 3 mrad of
    roll and 1 cm of height (a 32-beam sensor, 0.5 m voxels), so the odometry test missed most
    of a 3 s stop and the velocity error it should have removed grew the position error by
    1.4 cm/s. The map registrations jitter by ~0.3 mrad and ~1 mm in the directions they
    constrain well. Near the end of the passage the position along it is barely observable,
    its measurement jitters by 1 cm, and the factor flips between full and partial: left in,
    it cut the start stop of corridor/quadruped/os1-32 down to 4 of 30 frames.
    """
    free = m.free_directions if m is not None else None
    usable = m is not None and m_prev is not None
    if not usable or m.mode == "skipped" or m_prev.mode == "skipped":
        return odom_delta, free
    weak = np.hstack([_weak_directions(f, char_length) for f in (m, m_prev)])
    return np.linalg.inv(m_prev.T) @ m.T, weak if weak.size else None


def _ms(t0: float) -> float:
    return (time.perf_counter() - t0) * 1e3


def run(
    bag: str | Path,
    map_path: str | Path,
    out_dir: str | Path,
    config: EngineConfig | str | Path | None = None,
    preset: str | None = None,
    initial_pose: np.ndarray | None = None,
    progress: Callable[[int, int], None] | None = None,
    cancel: Callable[[], bool] | None = None,
) -> RunResult:
    from paloc.engine.outputs import OutputWriter, package_versions

    t_start = time.perf_counter()
    cfg = config if isinstance(config, EngineConfig) else load_config(config, preset)
    writer = OutputWriter(out_dir)
    run_info: dict = {
        "status": "running",
        "bag": str(bag),
        "map": str(map_path),
        "config": cfg.model_dump(mode="json"),
        "config_hash": cfg.config_hash(),
        "versions": package_versions(),
    }
    writer.write_run_json(run_info)
    from paloc.engine.initialization import DegenerateStartError

    args = (Path(bag), Path(map_path), cfg, writer, run_info)
    cache: dict = {}
    try:
        try:
            result = _run(*args, initial_pose, progress, cancel, cache)
        except DegenerateStartError as start:
            if initial_pose is not None or not cfg.init.deferred:
                raise
            T0, deferred = _deferred_start(args, start, progress, cancel, cache)
            result = _run(*args, T0, progress, cancel, cache, deferred=deferred)
    except BaseException as error:
        run_info["status"] = "cancelled" if isinstance(error, RunCancelledError) else "failed"
        run_info["error"] = str(error) or type(error).__name__
        run_info["timing"] = {"total_s": time.perf_counter() - t_start}
        writer.abort(run_info)
        raise
    run_info["timing"]["total_s"] = time.perf_counter() - t_start
    run_info["status"] = "finished"
    writer.commit(run_info)
    result.run_info = run_info
    return result


def _deferred_start(args, start, progress, cancel, cache) -> tuple[np.ndarray, dict]:
    """First pose of a run whose first scan cannot fix it: track from the first candidate
    until a later scan is placed in the map, then carry that correction back to frame 0.

    In a featureless passage every place along it fits the first scan; the map factors keep
    the track right across the passage except for one slide along it, and the IMU carries the
    distance. Where the scan first sees the end of the passage, ``relocalise`` finds the slide
    (and which of a symmetric pair the start was), and the same shift moves frame 0.
    """
    log.info("start is degenerate (%s); tracking until a later scan fixes it", start)
    probe = _Probe(start, until=float("inf"))
    for _ in range(len(start.candidates)):
        try:
            _run(*args, start.candidates[0], progress, cancel, cache, probe=probe)
        except _Relocalised as found:
            if found.T0 is not None:
                return found.T0, found.info
            i = found.info["family"]  # the scan confirmed another family: track from it
            start.candidates.insert(0, start.candidates.pop(i))  # free lines are shared
            probe = _Probe(start, until=float("inf"))
            continue
        break
    raise type(start)(
        f"{start}; no later scan could fix it either ({probe.tracked:.0f} s of the bag tracked, "
        f"init.deferred_seconds = {args[2].init.deferred_seconds:g})",
        start.candidates,
        start.directions,
    )


def _try_relocalise(probe: _Probe, prior, graph, k, points, stamp, cfg, threads) -> None:
    """Raise ``_Relocalised`` once the scan of frame k is placed in the map without doubt."""
    from paloc.engine.initialization import _yaw_between, relocalise

    T_k = graph.pose(k)
    moved = probe.last_try is None or np.linalg.norm(T_k[:3, 3] - probe.last_try) > RELOCALISE_MOVED
    if k == 0 or k % RELOCALISE_EVERY or not moved:
        return
    probe.last_try = T_k[:3, 3].copy()
    start = probe.start
    C0_inv = np.linalg.inv(start.candidates[0])
    starts = []
    for C in start.candidates:  # the other families, seen from this track
        M = C @ C0_inv
        starts.append((M @ T_k, [M[:3, :3] @ d for d in start.directions]))
    found = relocalise(prior, points, starts, cfg.init, threads)
    if found is None:
        return
    # the family whose view of this track the scan confirmed
    family = int(np.argmin([_yaw_between(found.T, S) for S, _ in starts]))
    if family:  # track again from that family's candidate: its shift is then a pure slide
        raise _Relocalised(None, {"family": family})
    # only the slide along the free directions: the track's rotation and lateral position are
    # right (map factors all along), one scan's refinement is rougher (mrad of pitch, which
    # 10 m back at frame 0 is centimetres of height)
    offset = found.T[:3, 3] - T_k[:3, 3]
    slide = sum(((offset @ d) * d for d in start.directions), np.zeros(3))
    T0 = graph.pose(0)
    T0[:3, 3] += slide
    info = {
        "frame": k,
        "t": stamp,
        "fitness": found.fitness,
        "rmse": found.rmse,
        "shift_m": float(np.linalg.norm(slide)),
        "directions": [np.asarray(d).round(6).tolist() for d in start.directions],
        "first_scan": str(start),
    }
    raise _Relocalised(T0, info)


def _run(
    bag,
    map_path,
    cfg,
    writer,
    run_info,
    initial_pose,
    progress,
    cancel,
    cache: dict,
    probe: _Probe | None = None,
    deferred: dict | None = None,
) -> RunResult | None:
    """One pass over the bag. ``probe``: tracking a degenerate start (raises ``_Relocalised``
    or, at the end, nothing: no outputs). ``deferred``: the pass after a successful probe."""
    import small_gicp

    from paloc.engine.degeneracy import conditioning_covariance
    from paloc.engine.graph import PalocGraph
    from paloc.engine.imu_factor import preintegrate, preintegration_params
    from paloc.engine.initialization import initialise
    from paloc.engine.map_factor import MapMatcher, PriorMap
    from paloc.engine.odometry import ExternalOdometry, KissOdometry
    from paloc.engine.zupt import StopTracker, detect
    from paloc.io.bag_reader import SequenceReader
    from paloc.io.map_loader import load_map

    threads = cfg.num_threads
    warnings: list[str] = []
    timing: dict = {}
    t0 = time.perf_counter()
    reader = SequenceReader(bag, lidar_topic=cfg.input.lidar_topic, imu_topic=cfg.input.imu_topic)
    try:
        info = reader.info()
        imu = reader.imu() if reader.imu_topic else None
        if imu is not None and len(imu) < 2:
            imu = None
        if imu is None and cfg.input.require_imu:
            raise ConfigError(
                "input.require_imu", f"{bag} has no IMU samples but the config requires an IMU"
            )
        T_imu_lidar, extr_src = _extrinsic(cfg, bag)
        run_info["input"] = {
            "lidar_topic": reader.lidar_topic,
            "imu_topic": reader.imu_topic if imu is not None else None,
            "scans": info.scan_count,
            "imu_samples": 0 if imu is None else len(imu),
            "T_imu_lidar": T_imu_lidar.tolist(),
            "T_imu_lidar_source": extr_src,
        }
        timing["read_setup_s"] = time.perf_counter() - t0

        t0 = time.perf_counter()
        if "prior" not in cache:
            pmap = load_map(map_path)
            cache["raw_points"] = len(pmap)
            cache["prior"] = PriorMap(
                pmap.points, cfg.map_factor.map_voxel, cfg.map_factor.normal_neighbors, threads
            )
        prior = cache["prior"]
        if len(prior) < 100:
            raise InputFileError(map_path, f"only {len(prior)} map points after downsampling")
        timing["map_setup_s"] = time.perf_counter() - t0
        run_info["map_points"] = {"raw": cache["raw_points"], "downsampled": len(prior)}

        start = info.start + cfg.input.start if cfg.input.start is not None else None
        stop = info.start + cfg.input.stop if cfg.input.stop is not None else None
        total = info.scan_count
        use_imu = imu is not None and cfg.imu.enabled
        if cfg.odometry.source == "external":
            odo = ExternalOdometry(reader, cfg.odometry)
            total = sum(t.count for t in reader.topics if t.name == cfg.odometry.cloud_topic)
        else:
            odo = KissOdometry(
                cfg.odometry,
                T_imu_lidar,
                cfg.input.min_range,
                cfg.input.max_range,
                imu,
                threads,
                cfg.input.max_points,
            )
        # tracking a degenerate start keeps the free direction free: a weak measurement along
        # it would pull the track towards the map and bend the shift that places frame 0
        mcfg = cfg.map_factor
        if probe is not None:
            mcfg = mcfg.model_copy(update={"weak_sigma": 0.0})
        matcher = MapMatcher(prior, mcfg, threads)
        graph = PalocGraph(cfg, use_imu=use_imu)
        pim_params = preintegration_params(cfg.imu) if use_imu else None
        stops = StopTracker(cfg.zupt.margin_frames)
        rows_by_frame: dict[int, dict] = {}

        stamps: list[float] = []
        odo_poses: list[np.ndarray] = []
        map_clouds: list[np.ndarray] = []
        diag: list[dict] = []
        k = -1
        done = 0
        m_prev = None
        for scan, make_step in odo.frames(reader, start, stop):
            done += 1
            if cancel is not None and cancel():
                raise RunCancelledError(f"cancelled after {done - 1} of {total} frames")
            t_frame = time.perf_counter()
            rng = np.linalg.norm(scan.points, axis=1) if len(scan) else np.zeros(0)
            valid = int(np.sum((rng > cfg.input.min_range) & (rng < cfg.input.max_range)))
            if valid < cfg.input.min_points:
                msg = (
                    f"scan at {scan.stamp:.3f} s has {valid} valid points "
                    f"(< {cfg.input.min_points}); skipped"
                )
                log.warning(msg)
                warnings.append(msg)
                diag.append(
                    {"frame": -1, "t": scan.stamp, "points": valid, "map_mode": "scan_skipped"}
                )
                if progress:
                    progress(done, total)
                continue
            step = make_step()
            ms_odom = _ms(t_frame)
            row: dict = {"t": f"{scan.stamp:.9f}", "points": valid}
            t_map = time.perf_counter()
            if k < 0:
                acc0 = None
                if imu is not None:
                    w = imu.window(
                        scan.stamp - cfg.init.accel_window / 2,
                        scan.stamp + cfg.init.accel_window / 2,
                    )
                    acc0 = w.acc.mean(axis=0) if len(w) else None
                init = initialise(
                    prior, step.points, cfg.init, acc0, initial_pose, threads, cfg.map_factor
                )
                if deferred is not None:
                    init.method = "deferred"
                elif init.degenerate_axes and probe is None:
                    warnings.append(
                        f"the start is degenerate along {init.degenerate_axes}: the given initial "
                        "pose is kept there, the map cannot confirm it"
                    )
                run_info["initialisation"] = init.to_dict()
                if deferred is not None:
                    run_info["initialisation"]["deferred"] = deferred
                if probe is not None:
                    probe.until = scan.stamp + cfg.init.deferred_seconds
                k = 0
                cov0 = None
                if init.degenerate_axes and deferred is None and initial_pose is not None:
                    init.T, cov0 = _keep_given(init, initial_pose, cfg)
                graph.add_first(scan.stamp, init.T, cov0)
                T_guess = init.T
                row["stationary"] = ""
            else:
                delta = np.linalg.inv(odo_poses[-1]) @ step.T
                T_prev = graph.pose(k)
                pim = None
                if use_imu:
                    pim = preintegrate(pim_params, imu, stamps[-1], scan.stamp, graph.bias(k))
                T_guess = _predict(graph, k, T_prev @ delta, pim, cfg.odometry.imu_prediction_after)
            t_map = time.perf_counter()
            m = matcher.match(step.points, T_guess) if cfg.map_factor.enabled else None
            ms_map = _ms(t_map)
            t_graph = time.perf_counter()
            if stamps:  # not the first frame
                dt = max(scan.stamp - stamps[-1], 1e-3)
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
                        oc.sigma_degenerate if use_imu else 3 * oc.sigma_trans,
                        free,
                    )
                k = graph.add_frame(scan.stamp, T_guess, delta, v_guess, pim, extra)
                window = imu.window(stamps[-1], scan.stamp) if imu is not None else None
                motion = _frame_motion(m, m_prev, delta, cfg.map_factor.char_length)
                z = detect(cfg.zupt, window, *motion)
                row["stationary"] = 0
                for kk, zz in stops.push(k, z):
                    graph.add_zupt(kk, zz.acc_mean)
                    rows_by_frame.get(kk, row)["stationary"] = 1
                row["imu_still"] = "" if z.imu_still is None else int(z.imu_still)
            m_prev = m
            if m is not None:
                if m.mode != "skipped":
                    graph.add_map_factor(k, m.T, m.information)
                row.update(_map_row(m))
            else:
                row["map_mode"] = "disabled"
            graph.update()
            ms_graph = _ms(t_graph)
            if probe is not None:
                probe.tracked = scan.stamp - stamps[0] if stamps else 0.0
                if scan.stamp > probe.until:
                    break
                _try_relocalise(probe, prior, graph, k, step.points, scan.stamp, cfg, threads)
            odo.set_velocity(_body_velocity(graph, k, use_imu, stamps, scan.stamp))
            if use_imu:
                R_k = graph.pose(k)[:3, :3]
                b = graph.bias(k)
                odo.set_imu_state(
                    scan.stamp,
                    R_k.T @ graph.velocity(k),
                    R_k.T @ np.array([0.0, 0.0, -cfg.imu.gravity]),
                    b.accelerometer(),
                    b.gyroscope(),
                )
            row.update(
                frame=k,
                ms_deskew_odom=round(ms_odom, 2),
                ms_map=round(ms_map, 2),
                ms_graph=round(ms_graph, 2),
                ms_total=round(_ms(t_frame), 2),
            )
            diag.append(row)
            rows_by_frame[k] = row
            stamps.append(scan.stamp)
            odo_poses.append(step.T)
            if cfg.output.assemble_map and k % max(cfg.output.map_every, 1) == 0:
                cloud = small_gicp.voxelgrid_sampling(step.points, cfg.output.map_voxel)
                kept = np.asarray(cloud.points())[:, :3].astype(np.float32)
                cap = cfg.output.max_points_per_frame
                if len(kept) > cap:  # bounded memory on long runs (float32, ~100 KB per frame)
                    kept = kept[np.linspace(0, len(kept) - 1, cap).astype(np.int64)]
                map_clouds.append(kept)
            else:
                map_clouds.append(np.zeros((0, 3), np.float32))
            if progress:
                progress(done, total)
        if k < 0:
            raise InputFileError(
                bag,
                f"no usable scan on {reader.lidar_topic} (all had too few points or none in range)",
            )
        if probe is not None:
            return None  # no scan placed the run: the caller reports the start's error

        t0 = time.perf_counter()
        values, smooth_info = graph.smooth()
        poses = graph.poses(values)
        try:
            cov = graph.covariances(values)
        except RuntimeError as error:  # an indeterminate direction; keep the run, flag it
            warnings.append(f"marginal covariances failed: {error}")
            cov = np.full((len(poses), 6, 6), np.nan)
        timing["smoothing_s"] = time.perf_counter() - t0

        stamps_a = np.asarray(stamps)
        T_map_odom = poses[0] @ np.linalg.inv(odo_poses[0])
        odo_map = np.einsum("ij,njk->nik", T_map_odom, np.asarray(odo_poses))
        writer.trajectory(stamps_a, poses)
        writer.odometry(stamps_a, odo_map)
        writer.covariance(cov)
        writer.diagnostics(diag)
        if cfg.output.assemble_map:
            t0 = time.perf_counter()
            parts = [
                c @ P[:3, :3].T.astype(np.float32) + P[:3, 3].astype(np.float32)
                for c, P in zip(map_clouds, poses, strict=True)
                if len(c)
            ]
            merged = np.vstack(parts).astype(np.float64) if parts else np.zeros((0, 3))
            merged = np.asarray(
                small_gicp.voxelgrid_sampling(merged, cfg.output.map_voxel).points()
            )[:, :3]
            writer.point_map(merged)
            timing["map_assembly_s"] = time.perf_counter() - t0

        modes = [r.get("map_mode") for r in diag]
        frames = len(stamps)
        stage = {
            name: float(np.mean([r[name] for r in diag if name in r]))
            for name in ("ms_deskew_odom", "ms_map", "ms_graph", "ms_total")
        }
        timing.update(
            frames=frames,
            per_frame_ms=stage,
            peak_rss_mb=resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024,
            smoothing=smooth_info,
        )
        skipped = modes.count("skipped")
        if frames and skipped > 0.5 * frames:
            warnings.append(
                f"map factor skipped on {skipped} of {frames} frames: "
                "does the map cover the sequence?"
            )
        run_info.update(
            frames=frames,
            map_factor={m: modes.count(m) for m in ("full", "partial", "skipped", "scan_skipped")},
            factors=graph.stats.factors,
            gravity_estimate=None if graph.gravity() is None else graph.gravity().tolist(),
            warnings=warnings,
            timing=timing,
        )
        return RunResult(
            Path(writer.dir), frames, stamps_a, poses, odo_map, diag, run_info, warnings
        )
    finally:
        reader.close()


# sigma (m) of the first-pose prior along the body axes a given start cannot be checked on
GIVEN_SIGMA = 1e-3


def _keep_given(init, given: np.ndarray, cfg: EngineConfig) -> tuple[np.ndarray, np.ndarray]:
    """The refined first pose with the given position along the axes the scan cannot fix,
    and a first-pose prior that holds it there.

    Along a passage only the caller knows where the run starts: the refinement and the graph
    would otherwise move it by centimetres on noise (the prior's 5 cm sigma let it drift 7 cm
    on a quadruped run that never leaves the passage).
    """
    T = np.array(init.T, float)
    R, p_given = T[:3, :3], np.asarray(given, float)[:3, 3]
    body = R.T @ (T[:3, 3] - p_given)
    axes = ["xyz".index(a) for a in init.degenerate_axes]
    body[axes] = 0.0
    T[:3, 3] = p_given + R @ body
    g = cfg.graph
    sig = np.array([g.prior_sigma_rot] * 3 + [g.prior_sigma_trans] * 3)
    sig[[3 + a for a in axes]] = GIVEN_SIGMA
    return T, np.diag(sig**2)


def _predict(graph, k: int, T_odom: np.ndarray, pim, after: int) -> np.ndarray:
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


def _body_velocity(graph, k: int, use_imu: bool, stamps: list[float], stamp: float):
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


def _map_row(m) -> dict:
    row = {
        "map_mode": m.mode,
        "map_reason": m.reason,
        "inliers": m.inliers,
        "fitness": round(m.fitness, 4),
        "residual": "" if m.mode == "skipped" else round(m.residual, 5),
    }
    d = m.degeneracy
    if d is not None:
        row.update({f"eig{i}": f"{v:.5g}" for i, v in enumerate(d.eigenvalues)})
        row.update(
            d_e=f"{d.d_e:.5g}",
            n_x=int(d.counts[0]),
            n_y=int(d.counts[1]),
            n_z=int(d.counts[2]),
            s_x=round(float(d.ratios[0]), 4),
            s_y=round(float(d.ratios[1]), 4),
            s_z=round(float(d.ratios[2]), 4),
            flagged_axes="".join(d.axis_flags),
            kept_rank=d.kept_rank,
        )
    return row
