"""``paloc view``: look at a run in 3D before trusting it, live or as a ``.viser`` recording."""

from __future__ import annotations

import time
from pathlib import Path
from typing import TYPE_CHECKING, Annotated

import typer

if TYPE_CHECKING:
    import numpy as np

    from paloc.viewer.run_outputs import RunOutputs
    from paloc.viewer.scene_options import SceneOptions
    from paloc.viewer.slam_overlay import SlamOverlay

# -- the arguments and options of ``paloc view``, each spelled once as an Annotated type ---
RunDir = Annotated[Path, typer.Argument(help="Run output directory (has trajectory.tum).")]
MapPath = Annotated[
    Path | None, typer.Option("--map", help="Prior map; default: the map in run.json.")
]
Host = Annotated[str, typer.Option(help="Address the live server listens on.")]
Port = Annotated[int, typer.Option(help="Live server port (0: any free port; busy: the next one).")]
Record = Annotated[
    Path | None,
    typer.Option("--record", help="Write a .viser recording here instead of serving."),
]
MaxMapPoints = Annotated[
    int | None,
    typer.Option(
        help="Prior map points shown at start (a finer level is hidden); default: the "
        "viewer's budget, SceneOptions.max_map_points."
    ),
]
Steps = Annotated[int, typer.Option(help="Animation steps in a recording.")]
Slam = Annotated[
    Path | None,
    typer.Option("--slam", help="A SLAM trajectory to score and show, coloured by error."),
]
SlamAlign = Annotated[str, typer.Option(help="Alignment of --slam: se3, sim3, none.")]
SlamMap = Annotated[
    Path | None, typer.Option(help="The SLAM map, coloured by its distance to the prior.")
]
Ceiling = Annotated[
    float | None,
    typer.Option(help="Hide map points this many m above the highest pose (indoors)."),
]


def view(
    run_dir: RunDir,
    map_path: MapPath = None,
    host: Host = "127.0.0.1",
    port: Port = 8080,
    record: Record = None,
    max_map_points: MaxMapPoints = None,
    steps: Steps = 100,
    slam: Slam = None,
    slam_align: SlamAlign = "se3",
    slam_map: SlamMap = None,
    ceiling: Ceiling = None,
) -> None:
    """Show the prior map by height, the trajectory coloured by its certification, degenerate
    frames with their weak direction, the odometry and the error-coloured assembled map in a
    viser 3D viewer; with --slam, a SLAM result coloured by its error."""
    import logging

    from paloc.viewer.recording import load_prior
    from paloc.viewer.run_outputs import load_run

    options = _scene_options(steps, max_map_points, ceiling)
    logging.getLogger("websockets").setLevel(logging.WARNING)
    run = load_run(run_dir, map_path)
    for warning in run.warnings:
        typer.echo(f"warning: {warning}", err=True)
    prior = load_prior(run)
    overlay = None
    if slam is not None:
        overlay = _score_slam(run, slam, slam_align, slam_map, prior)
    if record is not None:
        _record(run, record, options, prior, overlay)
    else:
        _serve(run, host, port, options, prior, overlay)


def _scene_options(steps: int, max_map_points: int | None, ceiling: float | None) -> SceneOptions:
    """The scene's limits from the options, checked before anything is loaded."""
    from paloc.errors import ConfigError
    from paloc.viewer.scene_options import SceneOptions

    if steps < 1:
        raise ConfigError("--steps", f"must be at least 1, got {steps}")
    if max_map_points is None:
        max_map_points = SceneOptions.max_map_points
    if max_map_points < 1:
        raise ConfigError("--max-map-points", f"must be at least 1, got {max_map_points}")
    return SceneOptions(max_map_points=max_map_points, max_steps=steps, ceiling=ceiling)


def _score_slam(
    run: RunOutputs,
    slam: Path,
    slam_align: str,
    slam_map: Path | None,
    prior: np.ndarray | None,
) -> SlamOverlay:
    """The SLAM trajectory (and map) scored against the run, its ATE printed."""
    from paloc.io.map_loader import load_map
    from paloc.viewer.slam_overlay import score_slam

    points = load_map(slam_map).points if slam_map is not None else None
    overlay = score_slam(run.trajectory, slam, slam_align, slam_map=points, prior_points=prior)
    typer.echo(
        f"{slam}: ATE RMSE {overlay.rmse * 100:.2f} cm ({slam_align}), "
        f"{len(overlay.errors)} poses matched"
    )
    return overlay


def _record(
    run: RunOutputs,
    record: Path,
    options: SceneOptions,
    prior: np.ndarray | None,
    overlay: SlamOverlay | None,
) -> None:
    """Write the recording and say what it holds."""
    from paloc.viewer.recording import record_run

    info = record_run(run, record, options, prior_points=prior, slam=overlay)
    typer.echo(
        f"wrote {info.path} ({info.bytes / 1e6:.2f} MB, {info.duration:.1f} s playback, "
        f"{info.stats.steps} steps, {info.seconds:.2f} s)"
    )


def _serve(
    run: RunOutputs,
    host: str,
    port: int,
    options: SceneOptions,
    prior: np.ndarray | None,
    overlay: SlamOverlay | None,
) -> None:
    """Serve the live viewer until Ctrl-C."""
    from paloc.viewer.live import LiveViewer

    viewer = LiveViewer(run, host, port, options, prior, overlay)
    shown = "127.0.0.1" if host in ("0.0.0.0", "") else host
    typer.echo(f"viewer: http://{shown}:{viewer.port}/  (Ctrl-C to stop)")
    try:
        while True:
            time.sleep(1.0)
    except KeyboardInterrupt:
        pass
    finally:
        viewer.stop()
