"""``paloc view``: look at a run in 3D before trusting it, live or as a ``.viser`` recording."""

from __future__ import annotations

import time
from pathlib import Path
from typing import Annotated

import typer


def view(
    run_dir: Annotated[Path, typer.Argument(help="Run output directory (has trajectory.tum).")],
    map_path: Annotated[
        Path | None, typer.Option("--map", help="Prior map; default: the map in run.json.")
    ] = None,
    host: Annotated[str, typer.Option(help="Address the live server listens on.")] = "127.0.0.1",
    port: Annotated[
        int, typer.Option(help="Live server port (0: any free port; busy: the next one).")
    ] = 8080,
    record: Annotated[
        Path | None,
        typer.Option("--record", help="Write a .viser recording here instead of serving."),
    ] = None,
    max_map_points: Annotated[
        int | None,
        typer.Option(
            help="Prior map points shown at start (a finer level is hidden); default: the "
            "viewer's budget, SceneOptions.max_map_points."
        ),
    ] = None,
    steps: Annotated[int, typer.Option(help="Animation steps in a recording.")] = 100,
    slam: Annotated[
        Path | None,
        typer.Option("--slam", help="A SLAM trajectory to score and show, coloured by error."),
    ] = None,
    slam_align: Annotated[str, typer.Option(help="Alignment of --slam: se3, sim3, none.")] = "se3",
    slam_map: Annotated[
        Path | None, typer.Option(help="The SLAM map, coloured by its distance to the prior.")
    ] = None,
    ceiling: Annotated[
        float | None,
        typer.Option(help="Hide map points this many m above the highest pose (indoors)."),
    ] = None,
) -> None:
    """Show the prior map by height, the trajectory coloured by its certification, degenerate
    frames with their weak direction, the odometry and the error-coloured assembled map in a
    viser 3D viewer; with --slam, a SLAM result coloured by its error."""
    import logging

    from paloc.errors import ConfigError
    from paloc.viewer.recording import load_prior, record_run
    from paloc.viewer.run_outputs import load_run
    from paloc.viewer.scene_options import SceneOptions

    if steps < 1:
        raise ConfigError("--steps", f"must be at least 1, got {steps}")
    if max_map_points is None:
        max_map_points = SceneOptions.max_map_points
    if max_map_points < 1:
        raise ConfigError("--max-map-points", f"must be at least 1, got {max_map_points}")
    logging.getLogger("websockets").setLevel(logging.WARNING)
    run = load_run(run_dir, map_path)
    for warning in run.warnings:
        typer.echo(f"warning: {warning}", err=True)
    options = SceneOptions(max_map_points=max_map_points, max_steps=steps, ceiling=ceiling)
    prior = load_prior(run)
    overlay = None
    if slam is not None:
        from paloc.io.map_loader import load_map
        from paloc.viewer.slam_overlay import score_slam

        points = load_map(slam_map).points if slam_map is not None else None
        overlay = score_slam(run.trajectory, slam, slam_align, slam_map=points, prior_points=prior)
        typer.echo(
            f"{slam}: ATE RMSE {overlay.rmse * 100:.2f} cm ({slam_align}), "
            f"{len(overlay.errors)} poses matched"
        )
    if record is not None:
        info = record_run(run, record, options, prior_points=prior, slam=overlay)
        typer.echo(
            f"wrote {info.path} ({info.bytes / 1e6:.2f} MB, {info.duration:.1f} s playback, "
            f"{info.stats.steps} steps, {info.seconds:.2f} s)"
        )
        return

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
