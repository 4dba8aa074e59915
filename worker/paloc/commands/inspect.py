"""``paloc inspect``: what is in a bag or a map, i.e. what a run has to be configured with."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Annotated

import typer


def _fmt_rate(rate: float | None) -> str:
    return "-" if rate is None else f"{rate:.2f}"


def _utc(stamp: float) -> str:
    from datetime import UTC, datetime

    return datetime.fromtimestamp(stamp, UTC).strftime("%Y-%m-%d %H:%M:%S UTC")


def _print_bag(info: dict) -> None:
    from rich.console import Console
    from rich.table import Table

    console = Console()
    console.print(f"[bold]{info['path']}[/bold]  ({info['format']} bag)")
    console.print(
        f"start {info['start']:.3f} s ({_utc(info['start'])}), duration {info['duration']:.2f} s"
    )
    topics = Table("topic", "type", "messages", "rate Hz", "use", title="topics")
    for t in info["topics"]:
        use = {info["lidar_topic"]: "lidar", info["imu_topic"]: "imu"}.get(t["name"], "")
        topics.add_row(t["name"], t["msgtype"], str(t["count"]), _fmt_rate(t["rate_hz"]), use)
    console.print(topics)
    if info["lidar_topic"] is None:
        console.print("[yellow]no sensor_msgs/PointCloud2 topic: nothing to localize[/yellow]")
    else:
        shape = "organized" if info["organized"] else "unorganized"
        console.print(
            f"lidar [bold]{info['lidar_topic']}[/bold] (frame {info['frame_id']!r}): "
            f"{info['scan_count']} scans, {info['points_per_scan']} points/scan ({shape})"
        )
        fields = Table("field", "datatype", "offset", "count", title="point fields")
        for f in info["point_fields"]:
            fields.add_row(f["name"], f["datatype"], str(f["offset"]), str(f["count"]))
        console.print(fields)
        console.print(f"per-point time: {info['time_convention']}")
    if info["imu_topic"] is None:
        console.print("[yellow]no sensor_msgs/Imu topic[/yellow]")
    else:
        console.print(f"imu [bold]{info['imu_topic']}[/bold]: {info['imu_count']} samples")


def _print_map(info: dict) -> None:
    from rich.console import Console
    from rich.table import Table

    console = Console()
    console.print(f"[bold]{info['path']}[/bold]  ({info['format']} map)")
    table = Table("", "x", "y", "z", title=f"{info['count']} points")
    for name in ("extent_min", "extent_max", "size"):
        table.add_row(name.replace("_", " "), *(f"{v:.3f}" for v in info[name]))
    console.print(table)
    console.print(
        f"coordinates: {info['storage']}, step {info['resolution_m']:.2g} m at the largest one"
    )
    if any(info["local_origin"]):
        origin = ", ".join(f"{v:.0f}" for v in info["local_origin"])
        console.print(
            f"far from zero: runs work relative to ({origin}) m, outputs in the map frame"
        )
    if info["dropped"]:
        console.print(f"[yellow]{info['dropped']} NaN/inf points dropped[/yellow]")
    for warning in info["warnings"]:
        console.print(f"[yellow]warning: {warning}[/yellow]")


def inspect(
    path: Annotated[
        Path,
        typer.Argument(
            help="A bag (.bag, .mcap, .db3, ROS2 bag dir) or a map (.pcd .ply .las .laz .e57)."
        ),
    ],
    as_json: Annotated[bool, typer.Option("--json", help="Print JSON on stdout.")] = False,
    lidar_topic: Annotated[str | None, typer.Option(help="PointCloud2 topic to use.")] = None,
    imu_topic: Annotated[str | None, typer.Option(help="Imu topic to use.")] = None,
) -> None:
    """Show what a bag or a map holds, to configure a run.

    For a bag: topics, types, rates, the LiDAR point fields and their time convention, the
    time span and counts. For a map: its points and extent. Also a ROS1 split-bag directory.
    """
    from paloc.io.map_loader import is_map_path, map_info

    if is_map_path(path):
        info = {"kind": "map", **map_info(path).to_dict()}
        printer = _print_map
    else:
        from paloc.io.bag_reader import SequenceReader

        with SequenceReader(path, lidar_topic, imu_topic, require_lidar=False) as reader:
            info = {"kind": "bag", **reader.info().to_dict()}
        printer = _print_bag
    if as_json:
        typer.echo(json.dumps(info, indent=2))
    else:
        printer(info)
