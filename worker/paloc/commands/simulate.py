"""``paloc simulate``: a simulated sequence (bag, prior map, exact GT) with a progress bar."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

_STAGES = {"map": "TLS prior map", "scans": "LiDAR sweeps"}


def simulate(
    out: Annotated[Path, typer.Option("--out", help="output directory")],
    scene: Annotated[
        str, typer.Option("--scene", help="mcr, corridor, multilevel or campus")
    ] = "mcr",
    platform: Annotated[str, typer.Option("--platform", help="handheld or quadruped")] = "handheld",
    lidar: Annotated[
        str, typer.Option("--lidar", help="os1-128, os1-64, os1-32, vlp16, hdl32 or hesai")
    ] = "os1-128",
    seconds: Annotated[float, typer.Option("--seconds", help="sequence length, s")] = 30.0,
    seed: Annotated[int, typer.Option("--seed", help="random seed")] = 0,
    formats: Annotated[
        list[str] | None,
        typer.Option("--formats", help="ros1, mcap, sqlite (repeat or comma-separate)"),
    ] = None,
    columns: Annotated[
        int | None, typer.Option("--columns", help="Ouster 512/1024/2048 columns")
    ] = None,
    imu_rate: Annotated[int, typer.Option("--imu-rate", help="200, 250, 320 or 400 Hz")] = 400,
    range_noise: Annotated[float, typer.Option("--range-noise", help="LiDAR sigma, m")] = 0.03,
    map_resolution: Annotated[
        float, typer.Option("--map-resolution", help="prior map voxel, m")
    ] = 0.025,
    noiseless: Annotated[
        bool, typer.Option("--noiseless", help="no sensor noise, dropouts or biases")
    ] = False,
    no_map: Annotated[bool, typer.Option("--no-map", help="skip the prior map")] = False,
    overwrite: Annotated[bool, typer.Option("--overwrite", help="replace existing files")] = False,
) -> None:
    """Simulate LiDAR + IMU in a scene and write bag(s), a TLS prior map and exact GT."""
    import time

    from pydantic import ValidationError
    from rich.console import Console

    from paloc.commands.progress import progress_bar
    from paloc.errors import ConfigError
    from paloc.sim.simulate import SimConfig, simulate_sequence

    fmts = [f.strip() for item in (formats or ["ros1"]) for f in item.split(",") if f.strip()]
    try:
        cfg = SimConfig(
            scene=scene,
            platform=platform,
            lidar=lidar,
            seconds=seconds,
            seed=seed,
            formats=fmts,
            columns=columns,
            imu_rate=imu_rate,
            range_noise=range_noise,
            map_resolution=map_resolution,
            noiseless=noiseless,
            write_map=not no_map,
            overwrite=overwrite,
        )
    except ValidationError as error:
        first = error.errors()[0]
        field = ".".join(str(x) for x in first["loc"]) or "config"
        raise ConfigError(field, first["msg"]) from None

    console = Console(stderr=True)
    t0 = time.perf_counter()
    with progress_bar("[bold]paloc simulate[/] {task.description}", console=console) as bar:
        tasks: dict[str, int] = {}

        def progress(stage: str, done: int, total: int) -> None:
            if stage not in tasks:
                tasks[stage] = bar.add_task(_STAGES.get(stage, stage), total=total)
            bar.update(tasks[stage], completed=done, total=total)

        result = simulate_sequence(cfg, out, progress=progress)
    meta = result.metadata
    console.print(
        f"{meta['num_scans']} scans ({meta['num_points']} points), {meta['num_imu']} IMU "
        f"samples, map {meta['map']['points'] or 0} points in {time.perf_counter() - t0:.1f} s"
    )
    for key, path in result.files.items():
        typer.echo(f"{key}: {path}")
