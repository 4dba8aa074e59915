"""``paloc simulate``: a simulated sequence (bag, prior map, exact GT) with a progress bar."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

_STAGES = {"map": "TLS prior map", "scans": "LiDAR sweeps"}
# what a fixed scene uses when an option is not given (a procedural world draws it instead)
_SCENE_DEFAULTS = {
    "platform": "handheld",
    "lidar": "os1-128",
    "seconds": 30.0,
    "imu_rate": 400,
    "range_noise": 0.03,
    "map_resolution": 0.025,
}


def simulate(
    out: Annotated[Path, typer.Option("--out", help="output directory")],
    world: Annotated[
        str, typer.Option("--world", help="scene (a fixed --scene) or procedural (from --seed)")
    ] = "scene",
    scene: Annotated[
        str | None, typer.Option("--scene", help="mcr, corridor, multilevel or campus")
    ] = None,
    platform: Annotated[
        str | None,
        typer.Option(
            "--platform", help="handheld or quadruped (scene: handheld; procedural: drawn)"
        ),
    ] = None,
    lidar: Annotated[
        str | None,
        typer.Option(
            "--lidar",
            help="os1-128, os1-64, os1-32, vlp16, hdl32, hesai (scene: os1-128; procedural: drawn)",
        ),
    ] = None,
    seconds: Annotated[
        float | None,
        typer.Option("--seconds", help="sequence length, s (scene: 30; procedural: drawn 60-180)"),
    ] = None,
    seed: Annotated[int, typer.Option("--seed", help="random seed (procedural: the world)")] = 0,
    formats: Annotated[
        list[str] | None,
        typer.Option("--formats", help="ros1, mcap, sqlite (repeat or comma-separate)"),
    ] = None,
    columns: Annotated[
        int | None, typer.Option("--columns", help="Ouster 512/1024/2048 columns")
    ] = None,
    imu_rate: Annotated[
        int | None,
        typer.Option("--imu-rate", help="200, 250, 320 or 400 Hz (scene: 400; procedural: drawn)"),
    ] = None,
    range_noise: Annotated[
        float | None,
        typer.Option("--range-noise", help="LiDAR sigma, m (scene: 0.03; procedural: drawn)"),
    ] = None,
    dropout: Annotated[
        float | None, typer.Option("--dropout", help="LiDAR no-return probability")
    ] = None,
    speed: Annotated[float | None, typer.Option("--speed", help="cruise speed, m/s")] = None,
    rooms: Annotated[
        int | None, typer.Option("--rooms", help="procedural: number of rooms (drawn 3-8)")
    ] = None,
    people: Annotated[
        int | None, typer.Option("--people", help="procedural: people walking (drawn 0-6)")
    ] = None,
    map_resolution: Annotated[
        float | None,
        typer.Option(
            "--map-resolution", help="prior map voxel, m (scene: 0.025; procedural: sized to 2-6 M)"
        ),
    ] = None,
    noiseless: Annotated[
        bool, typer.Option("--noiseless", help="no sensor noise, dropouts or biases")
    ] = False,
    no_map: Annotated[bool, typer.Option("--no-map", help="skip the prior map")] = False,
    overwrite: Annotated[bool, typer.Option("--overwrite", help="replace existing files")] = False,
) -> None:
    """Simulate LiDAR + IMU in a scene or a procedural world; write bag(s), a TLS prior map
    and exact GT."""
    import time

    from pydantic import ValidationError
    from rich.console import Console

    from paloc.commands.progress import progress_bar
    from paloc.errors import ConfigError
    from paloc.sim.simulate import SimConfig, simulate_sequence

    fmts = [f.strip() for item in (formats or ["ros1"]) for f in item.split(",") if f.strip()]
    given = {
        "platform": platform,
        "lidar": lidar,
        "seconds": seconds,
        "columns": columns,
        "imu_rate": imu_rate,
        "range_noise": range_noise,
        "dropout": dropout,
        "speed": speed,
        "rooms": rooms,
        "people": people,
        "map_resolution": map_resolution,
    }
    kwargs = {k: v for k, v in given.items() if v is not None}
    if world == "procedural" and scene is not None:
        raise ConfigError("scene", "--scene is for --world scene; a procedural world has none")
    if world != "procedural":
        kwargs = {**_SCENE_DEFAULTS, **kwargs, "scene": scene or "mcr"}
    try:
        cfg = SimConfig(
            world=world,
            seed=seed,
            formats=fmts,
            noiseless=noiseless,
            write_map=not no_map,
            overwrite=overwrite,
            **kwargs,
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
    if "world" in meta:
        c = result.config
        console.print(
            f"procedural world {c.seed}: {len(meta['world']['rooms'])} rooms, "
            f"{len(meta['world']['corridors'])} corridors; {c.lidar}, {c.platform}, "
            f"{c.seconds:g} s, IMU {c.imu_rate} Hz"
        )
    console.print(
        f"{meta['num_scans']} scans ({meta['num_points']} points), {meta['num_imu']} IMU "
        f"samples, map {meta['map']['points'] or 0} points in {time.perf_counter() - t0:.1f} s"
    )
    for key, path in result.files.items():
        typer.echo(f"{key}: {path}")
