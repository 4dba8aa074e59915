"""PALoc end to end (Fig. 3), in stages: open the inputs -> initialise (the start, deferred
when the first scan cannot fix it) -> track (odometry, IMU, ZV/NM/NG, map factor, ISAM2; loss
detection and relocalisation) -> smooth (batch pass, marginals) -> widen the covariances by
what the registrations say (an honest sigma) -> certify (the quality verdict) -> write.

A numerical failure of the solver never ends the run: the graph goes on in a new segment
(``graph.PalocGraph``), the frames around the failure are not certified, and ``run.json``
counts it (``solver_recoveries``) and lists it in ``events``.

``run`` is the one entry point for the CLI and the worker service: it takes a progress
callback ``progress(done, total)`` and a cancel check ``cancel() -> bool`` polled every frame.
"""

from __future__ import annotations

import resource
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from paloc.core.arrays import FloatArray
from paloc.engine.config import EngineConfig
from paloc.engine.config_loader import load_config
from paloc.engine.deferred_start import StartWatch, deferred_start
from paloc.engine.diagnostics import Row
from paloc.engine.frames import RunCancelledError
from paloc.engine.initialization import DegenerateStartError
from paloc.engine.inputs import Inputs, open_inputs
from paloc.engine.live import LiveTrajectory
from paloc.engine.outputs import OutputWriter, ScanSample, assemble_map, package_versions
from paloc.engine.quality import Quality, certify
from paloc.engine.smoothing import Smoothed, smooth
from paloc.engine.start import FirstScan, Start, first_scan, given_start, place_start
from paloc.engine.tracking import Track, Tracker
from paloc.engine.uncertainty import widened

__all__ = ["RunCancelledError", "RunResult", "run"]


@dataclass
class RunResult:
    out_dir: Path
    frames: int
    stamps: FloatArray
    poses: FloatArray
    odometry: FloatArray
    diagnostics: list[Row]
    run_info: dict[str, Any]
    warnings: list[str] = field(default_factory=list)


def run(
    bag: str | Path,
    map_path: str | Path,
    out_dir: str | Path,
    config: EngineConfig | str | Path | None = None,
    preset: str | None = None,
    initial_pose: FloatArray | None = None,
    progress: Callable[[int, int], None] | None = None,
    cancel: Callable[[], bool] | None = None,
) -> RunResult:
    t_start = time.perf_counter()
    cfg = config if isinstance(config, EngineConfig) else load_config(config, preset)
    writer = OutputWriter(out_dir)
    run_info: dict[str, Any] = {
        "status": "running",
        "bag": str(bag),
        "map": str(map_path),
        "config": cfg.model_dump(mode="json"),
        "config_hash": cfg.config_hash(),
        "versions": package_versions(),
    }
    writer.write_run_json(run_info)
    try:
        with open_inputs(Path(bag), Path(map_path), cfg) as inputs:
            run_info["input"] = inputs.summary()
            run_info["map_points"] = {
                "raw": inputs.map_points_raw,
                "downsampled": len(inputs.prior),
            }
            run_info["map_cache"] = inputs.map_cache
            t0 = time.perf_counter()
            first = first_scan(inputs, cancel)
            start = initialise(inputs, first, inputs.to_local(initial_pose), progress, cancel)
            inputs.timing["initialisation_s"] = time.perf_counter() - t0
            run_info["initialisation"] = start.info
            live = LiveTrajectory(writer.dir, inputs.to_map)  # for a viewer following the run
            start, tracked = track(inputs, first, start, progress, cancel, live)
            live.write(tracked.trust, stage="smoothing")
            run_info["initialisation"] = start.info
            smoothed = smooth(tracked.graph, tracked.frames)
            map_error = cfg.quality.map_error_share * inputs.prior.noise
            smoothed = widened(smoothed, tracked.trust, cfg.map_factor.char_length, map_error)
            unconfirmed = start.info.get("confirmation", {}).get("unconfirmed")
            quality = certify(
                inputs.prior, tracked.trust, smoothed.poses, smoothed.covariances, cfg,
                doubt=unconfirmed,
            )  # fmt: skip
            result = write(writer, inputs, start, tracked, smoothed, quality, run_info)
    except BaseException as error:
        run_info["status"] = "cancelled" if isinstance(error, RunCancelledError) else "failed"
        run_info["error"] = str(error) or type(error).__name__
        run_info["timing"] = {"total_s": time.perf_counter() - t_start}
        writer.abort(run_info)
        raise
    run_info["timing"]["total_s"] = time.perf_counter() - t_start
    run_info["status"] = "finished"
    writer.commit(run_info)
    return result


def initialise(
    inputs: Inputs,
    first: FirstScan,
    given: FloatArray | None,
    progress: Callable[[int, int], None] | None,
    cancel: Callable[[], bool] | None,
) -> Start:
    """Frame 0 in the map: given, automatic, or deferred until later scans place it (the
    first scan fits several places, or a featureless passage anywhere along it)."""
    try:
        return place_start(inputs, first, given)
    except DegenerateStartError as refused:
        if given is not None or not inputs.cfg.init.deferred:
            raise
        return deferred_start(inputs, first, refused, progress, cancel)


def track(
    inputs: Inputs,
    first: FirstScan,
    start: Start,
    progress: Callable[[int, int], None] | None,
    cancel: Callable[[], bool] | None,
    live: LiveTrajectory | None = None,
) -> tuple[Start, Track]:
    """The tracking pass from ``start``, watched while an automatic start is not confirmed
    (``StartWatch``): if later scans place the run at another of the places that fitted the
    first scan, or the tracking breaks off over the first seconds of motion, the places that
    fitted (this one included: a burst of bad scans breaks tracking off too) are put to the
    vote of later scans (a deferred start), and the run is tracked again from the one they
    confirm; when none is confirmed, the start is refused. ``live`` follows each pass."""
    if start.method != "automatic" or not inputs.cfg.init.deferred:
        return start, Tracker(inputs, start, live=live).run(progress, cancel)
    watch = StartWatch(inputs, start)
    result = Tracker(inputs, start, watch=watch, live=live).run(progress, cancel)
    if watch.restart is None:
        start.info["confirmation"] = watch.summary()
        if watch.vote is not None and not watch.voted:
            start.info["confirmation"]["unconfirmed"] = (
                "no later scan confirmed the start: another place fits the first scan nearly "
                f"as well (inlier share {start.info['fitness']:.3f} and "
                f"{start.info['runner_up_fitness']:.3f})"
            )
        return start, result
    if watch.family is not None:  # the later scans voted for another place
        start = given_start(inputs, first, watch.candidates[watch.family], warn=False)
        start.info.update(method="deferred", deferred={"first_scan": watch.restart})
    else:
        refused = DegenerateStartError(f"initial pose: {watch.restart}", watch.candidates, [])
        start = deferred_start(inputs, first, refused, progress, cancel)
    return start, Tracker(inputs, start, live=live).run(progress, cancel)


def write(
    writer: OutputWriter,
    inputs: Inputs,
    start: Start,
    track: Track,
    smoothed: Smoothed,
    quality: Quality,
    run_info: dict[str, Any],
) -> RunResult:
    """Stage every output file and fill ``run_info``; the caller commits them."""
    from paloc.engine import diagnostics

    cfg = inputs.cfg
    diagnostics.add_quality(track.diag, quality)
    stamps = np.asarray(track.stamps)
    T_map_odom = smoothed.poses[0] @ np.linalg.inv(track.odo_poses[0])
    odo_local = np.einsum("ij,njk->nik", T_map_odom, np.asarray(track.odo_poses))
    # what is written leaves the engine's local frame here, back into the map's (inputs.py)
    poses, odo_map = inputs.to_map(smoothed.poses), inputs.to_map(odo_local)
    writer.trajectory(stamps, poses)
    writer.odometry(stamps, odo_map)
    writer.covariance(smoothed.covariances)  # body-frame tangent space: no origin in it
    writer.diagnostics(track.diag)
    if "T" in start.info:
        start.info["T"] = inputs.to_map(np.asarray(start.info["T"])).round(6).tolist()
    timing: dict[str, Any] = {**inputs.timing, "smoothing_s": smoothed.seconds}
    if cfg.output.assemble_map:
        t0 = time.perf_counter()
        points = cfg.output.scan_points
        sample = ScanSample(len(track.map_clouds), points) if points else None
        local = assemble_map(track.map_clouds, smoothed.poses, cfg.output.map_voxel, sample)
        writer.point_map(local + inputs.origin)
        if sample is not None:
            writer.frame_scans(*sample.arrays())
        timing["map_assembly_s"] = time.perf_counter() - t0
    timing.update(
        frames=track.frames,
        per_frame_ms=diagnostics.stage_means(track.diag),
        peak_rss_mb=resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024,
        smoothing=smoothed.info,
    )
    warnings = inputs.warnings + track.warnings + start.warnings + smoothed.warnings
    coverage = diagnostics.coverage_warning(track.diag, track.frames)
    if coverage:
        warnings.append(coverage)
    q = quality.summary
    if q["verdict"] != "pass":
        warnings.append(f"quality {q['verdict'].upper()}: " + "; ".join(q["reasons"]))
    graph = track.graph
    gravity = graph.gravity()
    run_info.update(
        frames=track.frames,
        map_factor=diagnostics.map_modes(track.diag),
        factors=graph.stats.factors,
        solver_recoveries=graph.stats.factors.get("solver_recovery", 0),
        gravity_estimate=None if gravity is None else gravity.tolist(),
        warnings=warnings,
        timing=timing,
        quality=quality.summary,
        events=track.events,
        imu_outliers=diagnostics.imu_outliers(inputs.imu_outliers, track.diag),
    )
    return RunResult(
        Path(writer.dir), track.frames, stamps, poses, odo_map, track.diag, run_info, warnings
    )
