"""``paloc simulate``: a simulated sequence (bag, prior map, exact GT) with a progress bar."""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING, Annotated

import typer

if TYPE_CHECKING:
    from rich.console import Console

    from paloc.sim.simulate import SimConfig, SimResult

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


def _triple(text: str) -> tuple[float, float, float]:
    from paloc.errors import ConfigError

    try:
        x, y, z = (float(v) for v in text.split(","))
    except ValueError:
        raise ConfigError("--scan-origin", f"{text!r} is not X,Y,Z") from None
    return x, y, z


# the options, one alias each so that the command's signature stays readable
Out = Annotated[Path, typer.Option("--out", help="output directory")]
World = Annotated[
    str,
    typer.Option(
        "--world",
        help="scene (a fixed --scene), procedural (from --seed) or scanned (--scan-map)",
    ),
]
SceneName = Annotated[
    str | None, typer.Option("--scene", help="mcr, corridor, multilevel or campus")
]
Platform = Annotated[
    str | None,
    typer.Option("--platform", help="handheld or quadruped (scene: handheld; procedural: drawn)"),
]
Lidar = Annotated[
    str | None,
    typer.Option(
        "--lidar",
        help="os1-128, os1-64, os1-32, vlp16, hdl32, hesai (scene: os1-128; procedural: drawn)",
    ),
]
Seconds = Annotated[
    float | None,
    typer.Option("--seconds", help="sequence length, s (scene: 30; procedural: drawn 60-180)"),
]
Seed = Annotated[int, typer.Option("--seed", help="random seed (procedural: the world)")]
Formats = Annotated[
    list[str] | None,
    typer.Option("--formats", help="ros1, mcap, sqlite (repeat or comma-separate)"),
]
Columns = Annotated[int | None, typer.Option("--columns", help="Ouster 512/1024/2048 columns")]
ImuRate = Annotated[
    int | None,
    typer.Option("--imu-rate", help="200, 250, 320 or 400 Hz (scene: 400; procedural: drawn)"),
]
RangeNoise = Annotated[
    float | None,
    typer.Option("--range-noise", help="LiDAR sigma, m (scene: 0.03; procedural: drawn)"),
]
Dropout = Annotated[float | None, typer.Option("--dropout", help="LiDAR no-return probability")]
Speed = Annotated[float | None, typer.Option("--speed", help="cruise speed, m/s")]
CarrierHeight = Annotated[
    float | None,
    typer.Option("--carrier-height", help="IMU above the floor, m (the platform's)"),
]
Rooms = Annotated[
    int | None, typer.Option("--rooms", help="procedural: number of rooms (drawn 3-8)")
]
People = Annotated[
    int | None, typer.Option("--people", help="procedural: people walking (drawn 0-6)")
]
MapResolution = Annotated[
    float | None,
    typer.Option(
        "--map-resolution", help="prior map voxel, m (scene: 0.025; procedural: sized to 2-6 M)"
    ),
]
ScanMap = Annotated[
    Path | None,
    typer.Option("--scan-map", help="scanned: the real point cloud (PCD, PLY, LAS/LAZ, E57)"),
]
ScanOrigin = Annotated[
    str | None,
    typer.Option("--scan-origin", help="scanned: where the scanner stood, X,Y,Z (0,0,0)"),
]
ScanMapVoxel = Annotated[
    float | None,
    typer.Option("--scan-map-voxel", help="scanned: prior map voxel, m (0.03)"),
]
MovedObject = Annotated[
    bool,
    typer.Option("--moved-object", help="scanned: a car in the world, not in the map"),
]
Noiseless = Annotated[bool, typer.Option("--noiseless", help="no sensor noise, dropouts or biases")]
NoMap = Annotated[bool, typer.Option("--no-map", help="skip the prior map")]
Overwrite = Annotated[bool, typer.Option("--overwrite", help="replace existing files")]


def simulate(
    out: Out,
    world: World = "scene",
    scene: SceneName = None,
    platform: Platform = None,
    lidar: Lidar = None,
    seconds: Seconds = None,
    seed: Seed = 0,
    formats: Formats = None,
    columns: Columns = None,
    imu_rate: ImuRate = None,
    range_noise: RangeNoise = None,
    dropout: Dropout = None,
    speed: Speed = None,
    carrier_height: CarrierHeight = None,
    rooms: Rooms = None,
    people: People = None,
    map_resolution: MapResolution = None,
    scan_map: ScanMap = None,
    scan_origin: ScanOrigin = None,
    scan_map_voxel: ScanMapVoxel = None,
    moved_object: MovedObject = False,
    noiseless: Noiseless = False,
    no_map: NoMap = False,
    overwrite: Overwrite = False,
) -> None:
    """Simulate LiDAR + IMU in a scene, a procedural world or a scanned world (a mesh of real
    points); write bag(s), a prior map and exact GT."""
    import time

    from rich.console import Console

    given = {
        "platform": platform,
        "lidar": lidar,
        "seconds": seconds,
        "columns": columns,
        "imu_rate": imu_rate,
        "range_noise": range_noise,
        "dropout": dropout,
        "speed": speed,
        "carrier_height": carrier_height,
        "rooms": rooms,
        "people": people,
        "map_resolution": map_resolution,
    }
    scanned = {
        "scan_map": scan_map,
        "scan_origin": scan_origin,
        "scan_map_voxel": scan_map_voxel,
        "scan_moved_object": moved_object or None,
    }
    flags = {"noiseless": noiseless, "write_map": not no_map, "overwrite": overwrite}
    cfg = _config(world, scene, seed, formats, given, scanned, flags)
    console = Console(stderr=True)
    t0 = time.perf_counter()
    _report(console, _run(cfg, out, console), t0)


def _config(
    world: str,
    scene: str | None,
    seed: int,
    formats: list[str] | None,
    given: dict,
    scanned: dict,
    flags: dict,
) -> SimConfig:
    """The ``SimConfig`` of the options: ``None`` is left to the world's defaults (a fixed
    scene's ``_SCENE_DEFAULTS``, a procedural world's draws); a bad value is a ConfigError."""
    from pydantic import ValidationError

    from paloc.errors import ConfigError
    from paloc.sim.simulate import SimConfig

    fmts = [f.strip() for item in (formats or ["ros1"]) for f in item.split(",") if f.strip()]
    kwargs = {k: v for k, v in given.items() if v is not None}
    if world in ("procedural", "scanned") and scene is not None:
        raise ConfigError("scene", f"--scene is for --world scene; a {world} world has none")
    if scanned["scan_origin"] is not None:
        scanned = {**scanned, "scan_origin": _triple(scanned["scan_origin"])}
    kwargs.update({k: v for k, v in scanned.items() if v is not None})
    if world == "scanned":  # a fixed scene's defaults, but its map is the real points
        defaults = {k: v for k, v in _SCENE_DEFAULTS.items() if k != "map_resolution"}
        kwargs = {**defaults, **kwargs}
    elif world != "procedural":
        kwargs = {**_SCENE_DEFAULTS, **kwargs, "scene": scene or "mcr"}
    try:
        return SimConfig(world=world, seed=seed, formats=fmts, **flags, **kwargs)
    except ValidationError as error:
        first = error.errors()[0]
        field = ".".join(str(x) for x in first["loc"]) or "config"
        raise ConfigError(field, first["msg"]) from None


def _run(cfg: SimConfig, out: Path, console: Console) -> SimResult:
    """``simulate_sequence`` with a progress bar per stage on ``console``."""
    from paloc.commands.progress import progress_bar
    from paloc.sim.simulate import simulate_sequence

    with progress_bar("[bold]paloc simulate[/] {task.description}", console=console) as bar:
        tasks: dict[str, int] = {}

        def progress(stage: str, done: int, total: int) -> None:
            if stage not in tasks:
                tasks[stage] = bar.add_task(_STAGES.get(stage, stage), total=total)
            bar.update(tasks[stage], completed=done, total=total)

        return simulate_sequence(cfg, out, progress=progress)


def _report(console: Console, result: SimResult, t0: float) -> None:
    """What was simulated and in how long (on ``console``), then every file written (stdout)."""
    import time

    meta = result.metadata
    if meta.get("world", {}).get("kind") == "scanned":
        w, t = meta["world"], result.timings
        made = "from the cache" if t["mesh_cached"] else f"built in {t['mesh_build_s']:.1f} s"
        console.print(
            f"scanned world {w['source']['file']}: {w['source']['points']} real points, mesh "
            f"{w['mesh']['triangles']} triangles ({made}), loop {w['route']['length']:.1f} m "
            f"({w['route']['shape']})"
        )
    elif "world" in meta:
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
