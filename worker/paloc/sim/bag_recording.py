"""The bags of a sequence: the LiDAR sweeps and the IMU samples, interleaved by stamp.

Before each sweep every IMU sample up to and including its header stamp is written, so a
reader that consumes the bag in order has the IMU it needs to deskew the sweep when it arrives.
The sweeps are only cast for the bags: a sequence without bags casts none.
"""

from __future__ import annotations

from collections.abc import Callable, Iterator
from contextlib import ExitStack, contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from paloc.sim.sim_metadata import IMU_FRAME

if TYPE_CHECKING:
    from paloc.io.bag_writer import BagWriter
    from paloc.sim.ground_truth import ScanStamps
    from paloc.sim.lidar import LidarSimulator, Sweep
    from paloc.sim.sequence_imu import SequenceImu

ProgressFn = Callable[[str, int, int], None]


@contextmanager
def open_bag_writers(files: dict[str, Path], formats: list[str]) -> Iterator[list[BagWriter]]:
    """A writer per format (``files["bag_<fmt>"]``, replaced), all closed on the way out."""
    from paloc.io.bag_writer import BagWriter

    writers = [BagWriter(files[f"bag_{fmt}"], fmt, overwrite=True) for fmt in formats]
    with ExitStack() as stack:
        for writer in writers:
            stack.enter_context(writer)
        yield writers


@dataclass(frozen=True)
class BagStreams:
    """Where the messages go: the bags, the topics and frames, the IMU's covariances."""

    writers: list[BagWriter]
    lidar_topic: str
    lidar_frame: str
    imu_topic: str
    imu_rate: int
    noise: dict  # the effective noise: the covariances follow the noise densities

    def write_imu(self, imu: SequenceImu, i0: int, i1: int) -> None:
        var_g = self.noise["gyro_noise_density"] ** 2 * self.imu_rate
        var_a = self.noise["acc_noise_density"] ** 2 * self.imu_rate
        for w in self.writers:
            w.write_imu_batch(
                self.imu_topic,
                imu.abs_ns[i0:i1],
                IMU_FRAME,
                imu.samples.acc[i0:i1],
                imu.samples.gyr[i0:i1],
                acc_cov=np.eye(3) * var_a,
                gyr_cov=np.eye(3) * var_g,
            )

    def write_sweep(self, stamp_ns: int, sweep: Sweep) -> None:
        for w in self.writers:
            w.write_pointcloud2(self.lidar_topic, stamp_ns, self.lidar_frame, sweep.cloud)


def record_sweeps(
    bags: BagStreams,
    lidar: LidarSimulator,
    imu: SequenceImu,
    scans: ScanStamps,
    observe: Callable[[Sweep], None],
    progress: ProgressFn | None,
) -> int:
    """Cast every sweep and write it after its IMU samples; returns the points cast."""
    points_total = 0
    i_imu = 0
    n_scans = len(scans)
    for k in range(n_scans):
        stamp_ns = int(scans.abs_ns[k])
        i_next = int(np.searchsorted(imu.abs_ns, stamp_ns, side="right"))
        bags.write_imu(imu, i_imu, i_next)  # IMU up to and including the scan stamp first
        i_imu = i_next
        sweep = lidar.sweep(scans.rel_ns[k] * 1e-9, index=k, stamp_abs=stamp_ns * 1e-9)
        points_total += len(sweep.t)
        observe(sweep)
        bags.write_sweep(stamp_ns, sweep)
        if progress is not None:
            progress("scans", k + 1, n_scans)
    bags.write_imu(imu, i_imu, len(imu.abs_ns))
    return points_total
