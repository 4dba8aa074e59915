"""What delivery needs of a finished run directory: the poses, their covariances and per-frame
certification, and where the run's inputs were (the bag for its IMU and /tf_static, the rig's
extrinsic, the IMU clock offset). The map and the viewer's extras are not read."""

from __future__ import annotations

import csv
import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from paloc.core.trajectory import Trajectory
from paloc.errors import InputFileError
from paloc.io.trajectory_io import read_tum

STATUSES = ("certified", "bridged", "lost")


@dataclass
class RunResult:
    directory: Path
    trajectory: Trajectory  # body (IMU) frame in the map frame, at sweep-start stamps
    covariance: np.ndarray | None  # (N, 6, 6) gtsam order [rot, trans], body frame
    status: np.ndarray  # (N,) certified / bridged / lost, "unknown" without diagnostics
    info: dict  # run.json

    @property
    def bag(self) -> Path | None:
        bag = self.info.get("bag")
        return Path(bag) if bag else None

    @property
    def input(self) -> dict:
        block = self.info.get("input")
        return block if isinstance(block, dict) else {}

    @property
    def imu_lidar_extrinsic(self) -> np.ndarray | None:
        T = self.input.get("T_imu_lidar")
        return None if T is None else np.asarray(T, dtype=np.float64)


def read_run(run_dir: str | Path) -> RunResult:
    run_dir = Path(run_dir)
    if not run_dir.is_dir():
        raise InputFileError(run_dir, "not a run directory")
    info_path = run_dir / "run.json"
    try:
        info = json.loads(info_path.read_text()) if info_path.is_file() else {}
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as error:
        raise InputFileError(info_path, f"not valid JSON ({error})") from error
    traj_path = run_dir / "trajectory.tum"
    if not traj_path.is_file():
        status = info.get("status", "unfinished") if isinstance(info, dict) else "unfinished"
        raise InputFileError(traj_path, f"missing: the run has no trajectory (status {status})")
    trajectory = read_tum(traj_path)
    n = len(trajectory)
    if n < 2:
        raise InputFileError(traj_path, f"{n} pose(s); poses between frames need at least 2")
    if np.any(np.diff(trajectory.timestamps) <= 0):
        raise InputFileError(traj_path, "stamps are not strictly increasing")
    covariance = None
    cov_path = run_dir / "covariance.npy"
    if cov_path.is_file():
        try:
            covariance = np.load(cov_path, allow_pickle=False)
        except (OSError, ValueError) as error:
            raise InputFileError(cov_path, f"cannot read ({error})") from error
        if covariance.shape != (n, 6, 6):
            raise InputFileError(cov_path, f"shape {covariance.shape}, expected ({n}, 6, 6)")
    status = _read_status(run_dir / "diagnostics.csv", n)
    return RunResult(
        run_dir, trajectory, covariance, status, info if isinstance(info, dict) else {}
    )


def _read_status(path: Path, n: int) -> np.ndarray:
    """Per-frame status from diagnostics.csv (rows are matched by their ``frame``; scans
    dropped before tracking have frame -1 and no pose)."""
    status = np.full(n, "unknown", dtype=object)
    if not path.is_file():
        return status
    try:
        with path.open(newline="") as fh:
            for line, row in enumerate(csv.DictReader(fh), start=2):
                try:
                    k = int(row.get("frame") or -1)
                except ValueError:
                    raise InputFileError(path, f"line {line}: frame is not an integer") from None
                if 0 <= k < n and row.get("status") in STATUSES:
                    status[k] = row["status"]
    except (OSError, UnicodeDecodeError, csv.Error) as error:
        raise InputFileError(path, f"cannot read diagnostics: {error}") from error
    return status
