"""Record a run's scene to a ``.viser`` file that viser's client plays back with a timeline.

The snapshot (map, odometry, markers, hidden trajectory steps) is taken first; then each step
reveals one trajectory node and moves the body frame, separated by ``insert_sleep`` so that the
playback runs at the run's own pace, compressed to at most ``max_duration`` seconds.
"""

from __future__ import annotations

import logging
import os
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from paloc.viewer.offline_server import offline_server
from paloc.viewer.run_outputs import RunOutputs, load_run
from paloc.viewer.scene import RunScene
from paloc.viewer.scene_options import SceneOptions, SceneStats
from paloc.viewer.slam_overlay import SlamOverlay

log = logging.getLogger(__name__)


@dataclass
class RecordingInfo:
    path: Path
    bytes: int
    duration: float  # playback seconds
    seconds: float  # wall time to build and write
    stats: SceneStats


def step_sleeps(stamps: np.ndarray, frames: np.ndarray, max_duration: float) -> np.ndarray:
    """Pause before each step: the run's time between step frames, scaled to fit."""
    dt = np.diff(stamps[frames])
    total = float(dt.sum())
    scale = min(1.0, max_duration / total) if total > 0 else 0.0
    return dt * scale if total > 0 else np.full(len(dt), max_duration / max(len(dt), 1))


def load_prior(run: RunOutputs) -> np.ndarray | None:
    from paloc.io.map_loader import load_map

    return None if run.prior_map is None else load_map(run.prior_map).points


def record_run(
    run: RunOutputs,
    out_path: str | Path,
    options: SceneOptions | None = None,
    max_duration: float = 60.0,
    prior_points: np.ndarray | None = None,
    slam: SlamOverlay | None = None,
) -> RecordingInfo:
    """Write the animated scene of ``run``; ``prior_points`` defaults to ``run.prior_map``;
    ``slam`` adds a scored SLAM trajectory (and map) coloured by its error."""
    t0 = time.perf_counter()
    out_path = Path(out_path)
    if prior_points is None:
        prior_points = load_prior(run)
    with offline_server() as server:
        scene = RunScene(server, run, options, prior_points, slam)
        serializer = server.get_scene_serializer()
        sleeps = step_sleeps(run.trajectory.timestamps, scene.frames, max_duration)
        for frame, sleep in zip(scene.frames[1:], sleeps, strict=True):
            serializer.insert_sleep(float(sleep))
            scene.show_until(int(frame))
        serializer.insert_sleep(0.5)  # hold the last frame before the timeline ends
        data = serializer.serialize()
    out_path.parent.mkdir(parents=True, exist_ok=True)
    tmp = out_path.with_name(out_path.name + ".partial")
    tmp.write_bytes(data)
    os.replace(tmp, out_path)  # a server never serves a half-written recording
    info = RecordingInfo(
        out_path, len(data), float(sleeps.sum()) + 0.5, time.perf_counter() - t0, scene.stats
    )
    log.info(
        "recorded %s: %.2f MB, %.1f s playback, %d steps, built in %.2f s",
        out_path,
        info.bytes / 1e6,
        info.duration,
        scene.stats.steps,
        info.seconds,
    )
    return info


def record_scene(
    run_dir: str | Path,
    out_path: str | Path,
    map_path: str | Path | None = None,
    options: SceneOptions | None = None,
    max_duration: float = 60.0,
) -> Path:
    """Record ``run_dir`` (prior map from ``map_path`` or run.json) to ``out_path``."""
    run = load_run(run_dir, map_path)
    for warning in run.warnings:
        log.warning(warning)
    return record_run(run, out_path, options, max_duration).path
