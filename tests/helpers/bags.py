"""Synthetic spinning-LiDAR sweeps and small bags in every format, with their truth."""

from __future__ import annotations

import numpy as np

from paloc.io.bag_writer import BagWriter
from paloc.sim.point_layouts import pack_points

T0_NS = 1_700_000_000_000_000_000


PERIOD = 0.1


NO_TIME = np.dtype({"names": ["x", "y", "z", "intensity"], "formats": ["<f4"] * 4})


ORGANIZED = {"ouster"}


def sweep(layout: str, index: int, rows: int = 16, cols: int = 128, seed: int = 0):
    """(structured cloud, stamp_ns, xyz (N, 3), t_rel (N,)) of one synthetic spinning sweep."""
    rng = np.random.default_rng(seed + index)
    t_col = np.arange(cols) / cols * PERIOD
    az = -2 * np.pi * t_col / PERIOD  # clockwise
    el = np.deg2rad(np.linspace(-15, 15, rows))[:, None]
    rng_m = rng.uniform(2, 60, (rows, cols))
    xyz = np.stack(
        [rng_m * np.cos(el) * np.cos(az), rng_m * np.cos(el) * np.sin(az), rng_m * np.sin(el)], -1
    )
    xyz[rng.random((rows, cols)) < 0.05] = np.nan  # non-returns
    stamp_ns = T0_NS + index * int(PERIOD * 1e9)
    t = np.broadcast_to(t_col, (rows, cols))
    if layout == "notime":
        cloud = np.zeros(rows * cols, NO_TIME)
        flat = xyz.reshape(-1, 3)
        cloud["x"], cloud["y"], cloud["z"] = flat.T
        order = np.argsort(np.tile(np.arange(cols), rows), kind="stable")  # azimuth order
        return cloud[order], stamp_ns, flat[order], t.reshape(-1)[order]
    if layout in ORGANIZED:
        cloud = pack_points(layout, xyz, t_col, stamp_ns * 1e-9, intensity=rng_m)
        return cloud, stamp_ns, xyz.reshape(-1, 3), t.reshape(-1)
    cloud = pack_points(layout, xyz.reshape(-1, 3), t.reshape(-1), stamp_ns * 1e-9)
    return cloud, stamp_ns, xyz.reshape(-1, 3), t.reshape(-1)


def write_sequence(path, fmt, layout="ouster", scans=3, imu_rate=200, extra=None, compression=None):
    """Bag with /points (+ /imu and /odom); returns the written truth. ``compression``:
    BagWriter's (lz4/bz2 chunks for ros1, zstd per message for ROS2)."""
    truth = [sweep(layout, i) for i in range(scans)]
    n_imu = int(scans * PERIOD * imu_rate)
    imu_ns = T0_NS + np.arange(n_imu) * (int(1e9 / imu_rate) if imu_rate else 0)
    rng = np.random.default_rng(7)
    acc, gyr = rng.normal(0, 1, (n_imu, 3)) + [0, 0, 9.81], rng.normal(0, 0.1, (n_imu, 3))
    with BagWriter(path, fmt, compression=compression) as writer:
        for cloud, stamp_ns, _, _ in truth:
            writer.write_pointcloud2("/points", stamp_ns, "lidar", cloud)
        if imu_rate:
            writer.write_imu_batch("/imu", imu_ns, "imu", acc, gyr)
        for topic, cloud in (extra or {}).items():
            writer.write_pointcloud2(topic, T0_NS, "lidar", cloud)
        writer.write(
            "/odom",
            "nav_msgs/msg/Odometry",
            T0_NS + 5,
            {"child_frame_id": "base", "pose": {"pose": {"position": {"x": 1.5}}}},
            frame_id="odom",
        )
    return truth, (imu_ns, acc, gyr)


# FusionPortable's ouster_ros::Point (as recorded): x y z intensity(f4) reflectivity(u2)
# ring(u1) ambient(u2) time(f4), with the time channel all zeros
FUSIONPORTABLE = np.dtype(
    {
        "names": ["x", "y", "z", "intensity", "reflectivity", "ring", "ambient", "time"],
        "formats": ["<f4", "<f4", "<f4", "<f4", "<u2", "u1", "<u2", "<f4"],
        "offsets": [0, 4, 8, 16, 20, 22, 24, 28],
        "itemsize": 48,
    }
)
