"""An Ouster pcap + JSON written as a bag the engine reads like any other.

Topics (frames as ouster-ros names them, so ``/tf_static`` gives the engine ``T_imu_lidar``):

- ``/ouster/points``: sensor_msgs/PointCloud2 in ``os_sensor``, one per sweep, the valid
  returns only (dense, unorganised), fields ``x y z intensity`` (float32, intensity =
  reflectivity), ``t`` (uint32 ns after the header stamp, ouster-ros' convention) and
  ``ring`` (uint16 beam index); header stamp = the sweep's first column timestamp;
- ``/ouster/imu``: sensor_msgs/Imu in ``os_imu`` (m/s^2, rad/s), when the pcap has IMU packets;
- ``/tf_static``: ``os_sensor -> os_lidar`` (lidar_to_sensor_transform) and
  ``os_sensor -> os_imu`` (imu_to_sensor_transform), in metres.

Stamps are the sensor's own clock, exactly (integer ns from the packets).
"""

from __future__ import annotations

import shutil
from collections.abc import Callable
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np
from scipy.spatial.transform import Rotation

from paloc.errors import InputFileError
from paloc.io.bag_writer import BagWriter
from paloc.io.ouster_metadata import OusterMetadata
from paloc.io.ouster_pcap import frame_to_scan, imu_samples, read_frames
from paloc.io.ouster_xyz import xyz_lut

POINTS_TOPIC = "/ouster/points"
IMU_TOPIC = "/ouster/imu"
SENSOR_FRAME, LIDAR_FRAME, IMU_FRAME = "os_sensor", "os_lidar", "os_imu"
CLOUD_DTYPE = np.dtype(
    {
        "names": ["x", "y", "z", "intensity", "t", "ring"],
        "formats": ["<f4", "<f4", "<f4", "<f4", "<u4", "<u2"],
        "offsets": [0, 4, 8, 12, 16, 20],
        "itemsize": 24,
    }
)


@dataclass
class ConversionSummary:
    bag: str
    sweeps: int
    points: int
    imu_samples: int
    imu_skipped: str | None  # why the IMU was not written

    def to_dict(self) -> dict:
        return asdict(self)


def _static_tf(parent: str, child: str, T_mm: np.ndarray, stamp_ns: int) -> dict:
    """A TransformStamped dict of a 4x4 with its translation in mm."""
    quat = Rotation.from_matrix(T_mm[:3, :3]).as_quat()
    return {
        "header": {"stamp": stamp_ns, "frame_id": parent},
        "child_frame_id": child,
        "transform": {
            "translation": dict(zip("xyz", (T_mm[:3, 3] * 1e-3).tolist(), strict=True)),
            "rotation": dict(zip("xyzw", quat.tolist(), strict=True)),
        },
    }


def convert_ouster(
    pcap: str | Path,
    meta: OusterMetadata,
    out: str | Path,
    fmt: str | None = None,
    overwrite: bool = False,
    lidar_port: int | None = None,
    imu_port: int | None = None,
    progress: Callable[[int], None] | None = None,
) -> ConversionSummary:
    """Write ``out`` (ROS1 ``.bag``, or ``fmt``) from ``pcap``; ``progress(sweeps)`` after each
    sweep. A failed conversion leaves no partial bag behind."""
    out = Path(out)
    stamps, acc, gyr, skipped = np.zeros(0, np.int64), np.zeros((0, 3)), np.zeros((0, 3)), None
    try:
        stamps, acc, gyr = imu_samples(pcap, meta, imu_port)
    except InputFileError as err:
        if meta.imu_profile == "LEGACY":
            raise
        skipped = err.problem
    if not len(stamps) and skipped is None:
        skipped = "no IMU packets in the pcap"
    lut = xyz_lut(meta)
    sweeps = points = 0
    bag = BagWriter(out, fmt, overwrite=overwrite)  # refuses an existing ``out`` untouched
    try:
        with bag as writer:
            for frame in read_frames(pcap, meta, lidar_port):
                scan = frame_to_scan(frame, lut)
                cloud = np.zeros(len(scan), dtype=CLOUD_DTYPE)
                for i, axis in enumerate("xyz"):
                    cloud[axis] = scan.points[:, i]
                cloud["intensity"] = scan.intensity
                cloud["t"] = np.rint(scan.times * 1e9).astype(np.uint32)  # exact: int ns * 1e-9
                cloud["ring"] = scan.ring
                stamp_ns = frame.first_ns
                if not sweeps:
                    transforms = [
                        _static_tf(SENSOR_FRAME, LIDAR_FRAME, meta.lidar_to_sensor, stamp_ns),
                        _static_tf(SENSOR_FRAME, IMU_FRAME, meta.imu_to_sensor, stamp_ns),
                    ]
                    writer.write(
                        "/tf_static", "tf2_msgs/msg/TFMessage", stamp_ns, {"transforms": transforms}
                    )
                writer.write_pointcloud2(POINTS_TOPIC, stamp_ns, SENSOR_FRAME, cloud)
                sweeps += 1
                points += len(scan)
                if progress is not None:
                    progress(sweeps)
            if len(stamps):
                writer.write_imu_batch(IMU_TOPIC, stamps, IMU_FRAME, acc, gyr)
    except BaseException:
        if out.is_dir():
            shutil.rmtree(out, ignore_errors=True)
        elif out.exists():
            out.unlink()
        raise
    return ConversionSummary(str(out), sweeps, points, len(stamps), skipped)
