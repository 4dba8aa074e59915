"""The exact ground-truth files of a sequence: body poses at IMU samples and scan stamps, and
the true IMU biases.

Scan k's header stamp is ``start + 0.1 k`` and the IMU period divides 0.1 s, so every scan
stamp is also an IMU sample time and both files are exact at their stamps.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from paloc.core.geometry import matrix_to_quat
from paloc.io.trajectory_io import write_tum_ns
from paloc.sim.sim_config import SCAN_PERIOD_NS

if TYPE_CHECKING:
    from paloc.sim.sequence_imu import SequenceImu
    from paloc.sim.sim_config import SimConfig
    from paloc.sim.trajectory import SplineTrajectory


@dataclass
class ScanStamps:
    rel_ns: np.ndarray  # header stamps after the sequence start
    abs_ns: np.ndarray  # absolute header stamps

    def __len__(self) -> int:
        return len(self.rel_ns)


def scan_stamps(config: SimConfig) -> ScanStamps:
    """One sweep every 0.1 s from the start; the last starts before the end."""
    n_scans = int(np.floor(config.seconds * 10 + 1e-9))
    rel_ns = np.arange(n_scans, dtype=np.int64) * SCAN_PERIOD_NS
    return ScanStamps(rel_ns, rel_ns + config.start_ns)


def write_ground_truth(
    files: dict[str, Path], traj: SplineTrajectory, imu: SequenceImu, scans: ScanStamps
) -> None:
    """``gt_imu``, ``gt_scans`` (TUM, ns stamps) and ``imu_bias`` (``t bax .. bgz``)."""
    R_i, p_i = traj.pose(imu.samples.t)
    write_tum_ns(files["gt_imu"], imu.abs_ns, p_i, matrix_to_quat(R_i))
    R_s, p_s = traj.pose(scans.rel_ns * 1e-9)
    write_tum_ns(files["gt_scans"], scans.abs_ns, p_s, matrix_to_quat(R_s))
    np.savetxt(
        files["imu_bias"],
        np.column_stack([imu.abs_ns * 1e-9, imu.samples.acc_bias, imu.samples.gyr_bias]),
        fmt=["%.9f"] + ["%.12e"] * 6,
        header="t bax bay baz bgx bgy bgz",
    )
