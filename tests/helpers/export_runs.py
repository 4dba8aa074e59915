"""A run directory whose frame poses are the simulator's exact poses: resampling is then
measured on its own, against the simulator's IMU-rate truth."""

from __future__ import annotations

import csv
import json
from pathlib import Path

import numpy as np

from paloc.io.trajectory_io import read_tum, write_tum
from paloc.sim.simulate import SimConfig, simulate_sequence


def simulated_sequence(root: Path, seconds: float = 8.0) -> dict[str, Path]:
    """A handheld VLP-16 walk through the mcr scene (IMU at 200 Hz); the simulator's files."""
    cfg = SimConfig(scene="mcr", lidar="vlp16", seconds=seconds, imu_rate=200, write_map=False)
    return simulate_sequence(cfg, root).files


def truth_run(root: Path, sim: dict, bridged: slice = slice(0, 0), sigma: float = 0.004) -> Path:
    """``root/run``: trajectory.tum = the exact poses at the scan stamps, covariances growing
    along the run, frames ``bridged`` marked bridged, the others certified."""
    frames = read_tum(sim["gt_scans"])
    n = len(frames)
    run = root / "run"
    run.mkdir(parents=True, exist_ok=True)
    write_tum(run / "trajectory.tum", frames)
    scale = np.linspace(1.0, 2.0, n)[:, None, None]
    cov = np.tile(np.diag([sigma / 10] * 3 + [sigma] * 3) ** 2, (n, 1, 1)) * scale
    cov[:, 3, 4] = cov[:, 4, 3] = 0.3 * cov[:, 3, 3]  # some correlation
    np.save(run / "covariance.npy", cov)
    status = np.full(n, "certified", dtype=object)
    status[bridged] = "bridged"
    with open(run / "diagnostics.csv", "w", newline="") as fh:
        writer = csv.writer(fh)
        writer.writerow(["frame", "t", "status"])
        writer.writerows([k, f"{t:.9f}", status[k]] for k, t in enumerate(frames.timestamps))
    meta = json.loads(Path(sim["metadata"]).read_text())
    info = {
        "status": "finished",
        "bag": str(sim["bag_ros1"]),
        "input": {"imu_topic": None, "T_imu_lidar": meta["T_imu_lidar"], "imu_time_offset_s": 0.0},
    }
    (run / "run.json").write_text(json.dumps(info))
    return run
