"""``deliver``: a run's ground truth at the stamps, in the frame and format a user asked for.

The named stages: read the run, choose the stamps, read the IMU (the run's bag; where it is not
at hand the poses between frames are interpolated, and the result says so), resample, move to
the sensor's frame, write. Shared by ``paloc export`` and the service's trajectory download.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from paloc.errors import ConfigError
from paloc.export.resample import Resampled, resample
from paloc.export.rig_frame import sensor_extrinsic
from paloc.export.run_result import RunResult, read_run
from paloc.export.stamps import stamps_at_rate, stamps_from_file, stamps_of_topic
from paloc.export.writers import FORMATS, write_result
from paloc.io.types import ImuData

SUFFIX = {
    "tum": ".tum",
    "kitti": ".kitti",
    "euroc": ".csv",
    "csv": ".csv",
    "bag": ".bag",
    "mcap": ".mcap",
}


@dataclass
class ExportRequest:
    """Exactly one of ``at`` (a stamps file), ``rate`` (Hz) or ``topic`` (of the run's bag or
    ``stamps_bag``); none: the run's own frame stamps."""

    at: Path | None = None
    rate: float | None = None
    topic: str | None = None
    stamps_bag: Path | None = None
    frame: str = "imu"
    extrinsic: str | None = None
    fmt: str = "tum"
    use_imu: bool = True
    bag: Path | None = None  # the run's bag, if it moved since the run
    source: str | None = None  # how the files' headers name the run (default: its directory)


@dataclass
class Delivery:
    result: Resampled
    files: list[Path]
    notes: list[str] = field(default_factory=list)


def deliver(run_dir: str | Path, out: str | Path, request: ExportRequest) -> Delivery:
    if request.fmt not in FORMATS:
        raise ConfigError("format", f"{request.fmt!r} is not one of {', '.join(FORMATS)}")
    run = read_run(run_dir)
    notes: list[str] = []
    bag = request.bag or run.bag
    stamps = choose_stamps(run, request, bag)
    T_imu_sensor = sensor_extrinsic(request.frame, request.extrinsic, run.imu_lidar_extrinsic, bag)
    imu = read_imu(run, bag, notes) if request.use_imu else None
    result = resample(run, stamps, imu, T_imu_sensor)
    if len(result.trajectory) == 0:
        raise ConfigError(
            "stamps",
            f"none of the {len(stamps)} stamps is inside the run's {run.trajectory.span_text()}",
        )
    frame = request.frame if request.extrinsic is None else request.frame or "sensor"
    Path(out).parent.mkdir(parents=True, exist_ok=True)
    source = request.source or str(run.directory)
    files = write_result(Path(out), result, request.fmt, frame, source)
    if result.dropped["outside"] or result.dropped["gap"]:
        notes.append(
            f"{result.dropped['outside']} stamps outside the run's span and "
            f"{result.dropped['gap']} inside gaps have no pose"
        )
    return Delivery(result, files, notes)


def choose_stamps(run: RunResult, request: ExportRequest, bag: Path | None) -> np.ndarray:
    given = [x is not None for x in (request.at, request.rate, request.topic)]
    if sum(given) > 1:
        raise ConfigError("stamps", "give one of --at, --rate or --topic")
    t = run.trajectory.timestamps
    if request.at is not None:
        return stamps_from_file(request.at)
    if request.rate is not None:
        return stamps_at_rate(float(t[0]), float(t[-1]), request.rate)
    if request.topic is not None:
        source = request.stamps_bag or bag
        if source is None or not Path(source).exists():
            raise ConfigError("topic", "the run's bag is not here; pass the bag with the topic")
        return stamps_of_topic(source, request.topic)
    return t.copy()


def read_imu(run: RunResult, bag: Path | None, notes: list[str]) -> ImuData | None:
    """The run's IMU in the LiDAR clock (its recorded offset removed), as the engine read it."""
    from paloc.io.bag_reader import SequenceReader

    if bag is None or not bag.exists():
        notes.append(f"the run's bag ({bag}) is not here: poses between frames are interpolated")
        return None
    config = (
        run.info.get("config", {}).get("input", {})
        if isinstance(run.info.get("config"), dict)
        else {}
    )
    with SequenceReader(
        bag,
        imu_topic=run.input.get("imu_topic") or None,
        require_lidar=False,
        acc_unit=config.get("imu_acc_unit", "auto"),
    ) as reader:
        if reader.imu_topic is None:
            notes.append("the bag has no IMU: poses between frames are interpolated")
            return None
        imu = reader.imu()
    offset = float(run.input.get("imu_time_offset_s") or 0.0)
    return ImuData(imu.t - offset, imu.acc, imu.gyr) if offset else imu
