"""``paloc run``: a prior-map-assisted trajectory from a bag, with a progress bar."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from paloc.commands.options import InitialPose, InitialPoseFile


def run(
    bag: Annotated[Path, typer.Argument(help="ROS1 .bag, ROS2 bag directory, .mcap or .db3")],
    map: Annotated[Path, typer.Option("--map", help="prior map (PCD, PLY, LAS/LAZ, E57)")],
    out: Annotated[Path, typer.Option("--out", help="output directory")],
    config: Annotated[Path | None, typer.Option("--config", help="engine config YAML")] = None,
    preset: Annotated[
        str | None,
        typer.Option("--preset", help="sensor preset: os1-128, os1-64, vlp16, hesai, livox"),
    ] = None,
    initial_pose: InitialPose = None,
    initial_pose_file: InitialPoseFile = None,
) -> None:
    """Estimate the body trajectory of BAG in the frame of the prior MAP.

    Exit code 0 when the quality verdict is pass, 3 when degraded, 4 when it fails (the
    trajectory is written in every case; run.json and diagnostics.csv say which frames are
    certified), 2 for bad input.
    """
    from rich.progress import TextColumn

    from paloc.commands.options import initial_pose as pose_option
    from paloc.commands.progress import progress_bar
    from paloc.engine.config_loader import load_config
    from paloc.engine.pipeline import run as run_pipeline

    cfg = load_config(config, preset)
    T0 = pose_option(initial_pose, initial_pose_file)
    with progress_bar("[bold]paloc run", TextColumn("{task.fields[rate]:.1f} frames/s")) as bar:
        task = bar.add_task("frames", total=None, rate=0.0)
        import time

        t0 = time.perf_counter()

        def progress(done: int, total: int) -> None:
            rate = done / max(time.perf_counter() - t0, 1e-6)
            bar.update(task, completed=done, total=total, rate=rate)

        result = run_pipeline(bag, map, out, cfg, initial_pose=T0, progress=progress)
    info = result.run_info
    init = info.get("initialisation", {})
    modes = info.get("map_factor", {})
    timing = info.get("timing", {})
    typer.echo(
        f"{result.frames} poses -> {out}/trajectory.tum  "
        f"(init {init.get('method')}: fitness {init.get('fitness', 0):.2f}, "
        f"rmse {init.get('rmse', 0):.3f} m; map factor full {modes.get('full', 0)} / "
        f"partial {modes.get('partial', 0)} / skipped {modes.get('skipped', 0)}; "
        f"{timing.get('frames', 0) / max(timing.get('total_s', 1e-9), 1e-9):.1f} frames/s)"
    )
    for warning in result.warnings:
        typer.echo(f"warning: {warning}", err=True)
    code = report_quality(info)
    if code:
        raise typer.Exit(code)


def report_quality(info: dict) -> int:
    """Print the quality verdict; the exit code it calls for (0 pass, 3 degraded, 4 fail)."""
    from paloc.commands.verdict import verdict_exit, verdict_line

    quality = info.get("quality")
    ended_early = info.get("error") if info.get("status") == "partial" else None
    code, _ = verdict_exit(quality)
    typer.echo(verdict_line(quality, ended_early), err=code != 0)
    return code
