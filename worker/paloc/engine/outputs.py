"""Run outputs, written so that an unfinished run never looks finished.

Every file is first written under a ``.partial`` name in the output directory and renamed only
after all of them exist; ``run.json`` (status, config, versions, timings) is written last, and on
failure or cancellation it is the only file that appears, with the status and the error.
While the run tracks, ``live.json`` holds the trajectory so far (``live.py``); committing or
aborting removes it.
"""

from __future__ import annotations

import csv
import json
import os
import platform
import time
from importlib import metadata
from pathlib import Path
from typing import Any

import numpy as np

from paloc.core.arrays import FloatArray
from paloc.engine.frame_clouds import FrameClouds, VoxelMerge
from paloc.engine.live import LIVE_FILE
from paloc.io.local_origin import FAR_M

TRAJECTORY_FILES = (
    "trajectory.tum",
    "trajectory.kitti",
    "times.txt",
    "covariance.npy",
    "diagnostics.csv",
    "odometry.tum",
    "map.pcd",
    "scans.npz",
)
MAX_SCAN_FRAMES = 2000  # frames in scans.npz: a 30-min run keeps every 9th (about 24 MB)

DIAG_COLUMNS = [
    "frame",
    "t",
    "points",
    "map_mode",
    "map_reason",
    "inliers",
    "fitness",
    "residual",
    "d_e",
    "eig0",
    "eig1",
    "eig2",
    "eig3",
    "eig4",
    "eig5",
    "n_x",
    "n_y",
    "n_z",
    "s_x",
    "s_y",
    "s_z",
    "flagged_axes",
    "kept_rank",
    "stationary",
    "imu_still",
    "imu_flagged",
    "trust",
    "track_state",
    "trust_reason",
    "odometry_dtrans",
    "odometry_drot",
    "odometry_rejected",
    "search",
    "status",
    "status_reason",
    "final_fitness",
    "final_offset_m",
    "final_offset_rad",
    "sigma_m",
    "ms_deskew_odom",
    "ms_map",
    "ms_graph",
    "ms_search",
    "ms_total",
]


def package_versions() -> dict[str, str]:
    out = {"python": platform.python_version()}
    for name in ("paloc", "gtsam", "small_gicp", "kiss-icp", "open3d", "numpy", "rosbags"):
        try:
            out[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            out[name] = "missing"
    return out


class OutputWriter:
    """Stages files in ``out_dir`` as ``<name>.partial`` and commits them together."""

    def __init__(self, out_dir: str | Path):
        self.dir = Path(out_dir)
        self.dir.mkdir(parents=True, exist_ok=True)
        self.staged: list[str] = []
        for name in (*TRAJECTORY_FILES, "run.json", LIVE_FILE):  # stale results of an older run
            (self.dir / name).unlink(missing_ok=True)

    def _tmp(self, name: str) -> Path:
        self.staged.append(name)
        return self.dir / f"{name}.partial"

    def trajectory(self, stamps: FloatArray, poses: FloatArray) -> None:
        from paloc.core.trajectory import Trajectory
        from paloc.io.trajectory_io import write_kitti, write_tum

        traj = Trajectory.from_matrices(np.asarray(stamps), np.asarray(poses))
        write_tum(self._tmp("trajectory.tum"), traj)
        write_kitti(self._tmp("trajectory.kitti"), traj, self._tmp("times.txt"))

    def odometry(self, stamps: FloatArray, poses: FloatArray) -> None:
        from paloc.core.trajectory import Trajectory
        from paloc.io.trajectory_io import write_tum

        write_tum(self._tmp("odometry.tum"), Trajectory.from_matrices(stamps, poses))

    def covariance(self, cov: FloatArray) -> None:
        with open(self._tmp("covariance.npy"), "wb") as fh:
            np.save(fh, np.asarray(cov, dtype=np.float64))

    def diagnostics(self, rows: list[dict[str, Any]]) -> None:
        with open(self._tmp("diagnostics.csv"), "w", newline="") as fh:
            writer = csv.DictWriter(fh, DIAG_COLUMNS, extrasaction="ignore")
            writer.writeheader()
            writer.writerows(rows)

    def point_map(self, points: FloatArray) -> None:
        """Binary PCD in float32, or float64 far from zero (UTM), where float32 steps are
        coarser than a millimetre."""
        from paloc.io.point_clouds import write_pcd

        points = np.asarray(points, np.float64)
        far = len(points) and np.abs(points).max() >= FAR_M
        write_pcd(self._tmp("map.pcd"), points, np.float64 if far else np.float32)

    def frame_scans(self, frames: np.ndarray, offsets: np.ndarray, points: np.ndarray) -> None:
        """``scans.npz``: frame ``frames[i]``'s points (body frame, float32) are
        ``points[offsets[i]:offsets[i + 1]]``."""
        with open(self._tmp("scans.npz"), "wb") as fh:
            np.savez(fh, frames=frames, offsets=offsets, points=points)

    def commit(self, run_info: dict[str, Any]) -> None:
        """Rename every staged file into place, then write run.json (status=finished)."""
        for name in self.staged:
            os.replace(self.dir / f"{name}.partial", self.dir / name)
        run_info = {**run_info, "status": run_info.get("status", "finished"), "files": self.staged}
        self.write_run_json(run_info)
        (self.dir / LIVE_FILE).unlink(missing_ok=True)  # the results replace the live view

    def abort(self, run_info: dict[str, Any]) -> None:
        """Drop staged files; run.json records why (status failed/cancelled)."""
        for name in self.staged:
            (self.dir / f"{name}.partial").unlink(missing_ok=True)
        (self.dir / "map.partial.pcd").unlink(missing_ok=True)
        self.staged = []
        self.write_run_json(run_info)
        (self.dir / LIVE_FILE).unlink(missing_ok=True)

    def write_run_json(self, run_info: dict[str, Any]) -> None:
        run_info = {**run_info, "written_at": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime())}
        tmp = self.dir / "run.json.partial"
        tmp.write_text(json.dumps(run_info, indent=2, default=_json_default))
        os.replace(tmp, self.dir / "run.json")


class ScanSample:
    """A thinned sample of the frames' own clouds (their shares of the map, body frame) for a
    viewer to overlay the current scan: at most ``max_frames`` frames, evenly strided, each
    evenly thinned to ``max_points``. Filled by ``assemble_map`` as it reads the clouds, so
    they are read once; ``arrays()`` as ``OutputWriter.frame_scans`` takes them."""

    def __init__(self, frames: int, max_points: int, max_frames: int = MAX_SCAN_FRAMES):
        self.stride = max(1, -(-frames // max_frames))
        self.max_points = max_points
        self.frames: list[int] = []
        self.parts: list[np.ndarray] = []

    def add(self, first: int, part: list[np.ndarray]) -> None:
        """The clouds of frames ``first``, ``first + 1``, ..."""
        for k in range(-first % self.stride, len(part), self.stride):
            cloud = part[k]
            if len(cloud) > self.max_points:
                cloud = cloud[np.linspace(0, len(cloud) - 1, self.max_points).astype(np.int64)]
            if len(cloud):
                self.frames.append(first + k)
                self.parts.append(cloud)

    def arrays(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        offsets = np.cumsum([0, *(len(c) for c in self.parts)]).astype(np.int64)
        points = np.vstack(self.parts) if self.parts else np.zeros((0, 3))
        return np.asarray(self.frames, np.int64), offsets, points.astype(np.float32)


def assemble_map(
    clouds: FrameClouds, poses: FloatArray, voxel: float, sample: ScanSample | None = None
) -> FloatArray:
    """The frames' clouds (body frame, float32) placed at their final poses, voxel-merged a
    chunk of frames at a time (``frame_clouds``); ``sample`` is given each chunk too."""
    merge = VoxelMerge(voxel)
    for first, part in clouds.chunks():
        if sample is not None:
            sample.add(first, part)
        placed = [
            c.astype(np.float64) @ P[:3, :3].T + P[:3, 3]
            for c, P in zip(part, poses[first : first + len(part)], strict=True)
            if len(c)
        ]
        if placed:
            merge.add(np.vstack(placed))
    return merge.centroids()


def _json_default(obj: object) -> object:
    if isinstance(obj, np.ndarray):
        return obj.tolist()
    if isinstance(obj, np.generic):
        return obj.item()
    if isinstance(obj, Path):
        return str(obj)
    raise TypeError(f"not JSON serialisable: {type(obj)}")
