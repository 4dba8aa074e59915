"""``paloc export``: a run's ground truth at any stamps, in any frame of the rig, in the
format the consumer reads (TUM, KITTI, EuRoC, CSV with sigmas and flags, ROS1 bag, MCAP)."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer


def export(
    run_dir: Annotated[Path, typer.Argument(help="Run output directory (has trajectory.tum).")],
    out: Annotated[Path, typer.Option("--out", "-o", help="File to write.")],
    at: Annotated[
        Path | None,
        typer.Option(help="A file of stamps (first column; s, or ns when 16+ digits)."),
    ] = None,
    rate: Annotated[float | None, typer.Option(help="Stamps every 1/RATE s over the run.")] = None,
    topic: Annotated[
        str | None,
        typer.Option(help="The header stamps of this topic (of the run's bag or --stamps-bag)."),
    ] = None,
    stamps_bag: Annotated[Path | None, typer.Option(help="The bag --topic is in.")] = None,
    frame: Annotated[
        str, typer.Option(help="imu (the run's body frame), lidar, or a /tf_static frame.")
    ] = "imu",
    extrinsic: Annotated[
        str | None,
        typer.Option(help="T_imu_sensor: 16 numbers (4x4 row-major) or 7 (x y z qx qy qz qw)."),
    ] = None,
    fmt: Annotated[
        str | None,
        typer.Option("--format", help="tum, kitti, euroc, csv, bag or mcap (default: from --out)."),
    ] = None,
    no_imu: Annotated[
        bool, typer.Option("--no-imu", help="SE(3) interpolation between frames, no IMU.")
    ] = False,
    bag: Annotated[Path | None, typer.Option(help="The run's bag, if it moved.")] = None,
) -> None:
    """Write the run's poses at the stamps asked for: between LiDAR frames by the IMU's motion
    (held to both frames' poses), each with its covariance and certification; a stamp in an
    uncertified span is flagged in every format, one outside the run gets no pose."""
    from paloc.export.deliver import ExportRequest, deliver
    from paloc.export.writers import FORMATS

    if fmt is None:
        suffix = out.suffix.lower().lstrip(".")
        fmt = {"txt": "tum", "csv": "csv"}.get(suffix, suffix)
        if fmt not in FORMATS:
            from paloc.errors import ConfigError

            raise ConfigError(
                "--format", f"cannot tell it from {out.name}; give one of {', '.join(FORMATS)}"
            )
    request = ExportRequest(at, rate, topic, stamps_bag, frame, extrinsic, fmt, not no_imu, bag)
    delivery = deliver(run_dir, out, request)
    result = delivery.result
    motion = (
        "IMU"
        if (result.motion == "imu").all()
        else (
            "interpolation" if (result.motion == "interpolated").all() else "IMU and interpolation"
        )
    )
    typer.echo(
        f"{len(result.trajectory)} poses ({100 * result.certified_share:.1f} % certified, "
        f"between frames by {motion}) in frame {frame} -> {', '.join(map(str, delivery.files))}"
    )
    for note in delivery.notes:
        typer.echo(f"note: {note}", err=True)
