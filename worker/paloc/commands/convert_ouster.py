"""``paloc convert-ouster``: an Ouster pcap + metadata JSON -> a bag ``paloc run`` reads."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer


def convert_ouster(
    pcap: Annotated[Path, typer.Argument(help="Ouster recording (.pcap, classic libpcap).")],
    out: Annotated[Path, typer.Option("--out", help="Bag to write (.bag ROS1, .mcap, .db3).")],
    meta: Annotated[
        Path | None,
        typer.Option(
            "--meta", help="Sensor metadata JSON (default: the JSON beside the pcap, same stem)."
        ),
    ] = None,
    lidar_port: Annotated[
        int | None, typer.Option(help="UDP port of the lidar packets (default: the JSON's).")
    ] = None,
    imu_port: Annotated[
        int | None, typer.Option(help="UDP port of the IMU packets (default: the JSON's).")
    ] = None,
    overwrite: Annotated[
        bool, typer.Option("--overwrite", help="Replace an existing bag.")
    ] = False,
) -> None:
    """Convert an Ouster pcap to a bag: PointCloud2 sweeps on /ouster/points (x y z intensity
    t ring, in os_sensor), Imu on /ouster/imu and the sensor's extrinsics on /tf_static."""
    from rich.console import Console

    from paloc.commands.progress import progress_bar
    from paloc.io.ouster_bag import IMU_TOPIC, POINTS_TOPIC
    from paloc.io.ouster_bag import convert_ouster as convert
    from paloc.io.ouster_metadata import OusterMetadata
    from paloc.io.ouster_pcap import find_metadata
    from paloc.io.pcap_file import check_pcap

    console = Console(stderr=True)
    check_pcap(pcap)
    metadata = OusterMetadata.load(meta if meta is not None else find_metadata(pcap))
    console.print(
        f"{pcap}: {metadata.prod_line or 'Ouster'} {metadata.lidar_mode} "
        f"{metadata.profile.name}, metadata {metadata.path}"
    )
    frame_bytes = (metadata.packet_size + 42) * metadata.packets_per_frame  # + Eth/IP/UDP
    estimate = max(1, pcap.stat().st_size // frame_bytes)
    with progress_bar("sweeps", console=console) as bar:
        task = bar.add_task("convert", total=estimate)
        summary = convert(
            pcap,
            metadata,
            out,
            overwrite=overwrite,
            lidar_port=lidar_port,
            imu_port=imu_port,
            progress=lambda n: bar.update(task, completed=min(n, estimate)),
        )
        bar.update(task, completed=estimate)
    per_sweep = summary.points / max(summary.sweeps, 1)
    imu = (
        f"{summary.imu_samples} IMU samples on {IMU_TOPIC}"
        if summary.imu_samples
        else f"no IMU ({summary.imu_skipped})"
    )
    typer.echo(
        f"wrote {summary.bag}: {summary.sweeps} sweeps ({per_sweep:.0f} points each) on "
        f"{POINTS_TOPIC}, {imu}, extrinsics on /tf_static"
    )
