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
        first = info.get("first_scans") or {}
        if first.get("points"):
            console.print(
                f"missing returns in the first {first['scans']} scans (dropped): "
                f"NaN {first['nan_share']:.1%}, (0, 0, 0) {first['zero_share']:.1%}"
            )
        if info.get("lidar_health"):
            console.print(f"lidar stamps: {_health(info['lidar_health'])}")
    if info["imu_topic"] is None:
        console.print("[yellow]no sensor_msgs/Imu topic[/yellow]")
    else:
        console.print(
            f"imu [bold]{info['imu_topic']}[/bold] (frame {info.get('imu_frame')!r}): "
            f"{info['imu_count']} samples"
        )
        if info.get("imu_unit"):
            console.print(f"imu acceleration: {info['imu_unit']['label']}")
        if info.get("imu_health"):
            console.print(f"imu stamps: {_health(info['imu_health'])}")
    storage = info.get("storage") or {}
    if storage:
        files = storage["files"]
        split = f"split over {len(files)} files" if len(files) > 1 else "1 file"
        console.print(f"storage: {split}, compression {', '.join(storage['compression'])}")
    extrinsic = info.get("extrinsic")
    if extrinsic is not None:
        source = extrinsic["source"] or (
            "not in /tf_static (a run takes input.T_imu_lidar, else metadata.json next to "
            "the bag, else identity)"
        )
        console.print(f"T_imu_lidar: {source}")
    offset = info.get("time_offset")
    if offset is not None:
        console.print(f"LiDAR/IMU time offset: {offset['label']}")


def _health(h: dict) -> str:
    from paloc.io.stream_health import StreamHealth

    text = StreamHealth(**h).label
    return text if StreamHealth(**h).clean else f"[yellow]{text}[/yellow]"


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


def _print_pcap(info: dict) -> None:
    from rich.console import Console

    console = Console()
    console.print(f"[bold]{info['path']}[/bold]  (Ouster pcap)")
    console.print(f"metadata: {info['metadata']}")
    sensor = " ".join(
        x
        for x in (
            info["sensor"],
            f"sn {info['serial']}" if info["serial"] else "",
            info["firmware"],
        )
        if x
    )
    console.print(
        f"sensor {sensor or '?'}, mode {info['lidar_mode']}, lidar profile {info['profile']} "
        f"({info['pixels_per_column']} x {info['columns_per_frame']}, "
        f"{info['packet_size']} B packets on UDP port {info['udp_port_lidar'] or 'any'})"
    )
    pts = info["points_per_sweep"]
    rate = "-" if info["rate_hz"] is None else f"{info['rate_hz']:.2f} Hz"
    duration = "-" if info["duration"] is None else f"{info['duration']:.2f} s"
    console.print(
        f"{info['sweeps']} sweeps ({info['complete_sweeps']} complete), {rate}, over {duration} "
        f"from {info['start']:.3f} s (sensor clock); {info['lidar_packets']} lidar packets"
        + (
            f", {info['fragmented_datagrams']} reassembled from IP fragments"
            if info["fragmented_datagrams"]
            else ""
        )
    )
    console.print(
        f"points per sweep (valid returns): mean {pts['mean']:.0f}, min {pts['min']}, "
        f"max {pts['max']} of {info['pixels_per_column'] * info['columns_per_frame']}"
    )
    if info["imu_error"]:
        console.print(f"[yellow]imu: {info['imu_error']}[/yellow]")
    elif info["imu_samples"]:
        imu_rate = "-" if info["imu_rate_hz"] is None else f"{info['imu_rate_hz']:.1f} Hz"
        console.print(f"imu: {info['imu_samples']} samples, {imu_rate} ({info['imu_profile']})")
    else:
        console.print("[yellow]no IMU packets[/yellow]")
    console.print("convert for a run: paloc convert-ouster PCAP --out BAG")


def _pcap_info(path: Path, meta: Path | None) -> dict:
    from paloc.io.ouster_info import describe_pcap
    from paloc.io.ouster_metadata import OusterMetadata
    from paloc.io.ouster_pcap import find_metadata
    from paloc.io.pcap_file import check_pcap

    check_pcap(path)
    metadata = OusterMetadata.load(meta if meta is not None else find_metadata(path))
    return {"kind": "ouster-pcap", **describe_pcap(path, metadata).to_dict()}


def inspect(
    path: Annotated[
        Path,
        typer.Argument(
            help="A bag (.bag, .mcap, .db3, ROS2 bag dir), a map (.pcd .ply .las .laz .e57) or "
            "an Ouster recording (.pcap, with its metadata JSON beside it or given by --meta)."
        ),
    ],
    as_json: Annotated[bool, typer.Option("--json", help="Print JSON on stdout.")] = False,
    lidar_topic: Annotated[str | None, typer.Option(help="PointCloud2 topic to use.")] = None,
    imu_topic: Annotated[str | None, typer.Option(help="Imu topic to use.")] = None,
    meta: Annotated[
        Path | None,
        typer.Option(
            "--meta", help="Ouster metadata JSON of a .pcap (default: the one beside it)."
        ),
    ] = None,
    offset_scans: Annotated[
        int,
        typer.Option(
            min=0,
            help=(
                "Scans of LiDAR odometry used to estimate the LiDAR/IMU time offset "
                "(a few hundred with turns in them; 0, the default, skips)."
            ),
        ),
    ] = 0,
) -> None:
    """Show what a bag or a map holds, to configure a run.

    For a bag: topics, types, rates, the LiDAR point fields and their time convention, the
    time span and counts, compression and split files, the share of missing returns, the
    IMU's acceleration unit, dropped messages and clock jumps, the extrinsic in /tf_static
    and the LiDAR/IMU time offset estimated from the first scans. For a map: its points and
    extent. Also a ROS1 split-bag directory. For an Ouster pcap: sensor, profile, sweeps,
    points per sweep, rate and IMU samples.
    """
    from paloc.io.map_loader import is_map_path, map_info

    if path.suffix.lower() in (".pcap", ".pcapng"):
        info = _pcap_info(path, meta)
        printer = _print_pcap
    elif is_map_path(path):
        info = {"kind": "map", **map_info(path).to_dict()}
        printer = _print_map
    else:
        from paloc.io.bag_reader import SequenceReader

        with SequenceReader(path, lidar_topic, imu_topic, require_lidar=False) as reader:
            bag = reader.checks(reader.info())
            if offset_scans and reader.lidar_topic and reader.imu_topic:
                bag.time_offset = _time_offset(reader, offset_scans)
            info = {"kind": "bag", **bag.to_dict()}
        printer = _print_bag
    if as_json:
        typer.echo(json.dumps(info, indent=2))
    else:
        printer(info)


def _time_offset(reader, scans: int) -> dict:
    """LiDAR/IMU clock offset from the first ``scans`` scans (engine/imu_lidar_offset.py)."""
    from paloc.engine.config import EngineConfig
    from paloc.engine.imu_lidar_offset import estimate_time_offset, odometry_rotations

    stamps, rotations = odometry_rotations(reader, EngineConfig(), scans)
    found = estimate_time_offset(stamps, rotations, reader.imu())
    return {**found.to_dict(), "label": found.label}
