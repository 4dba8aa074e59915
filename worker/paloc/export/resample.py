"""Poses at any stamps, with their covariance and certification, from a run's LiDAR-rate poses.

Between two frames the motion comes from the IMU (``imu_motion``), or by SE(3) interpolation
where the run has no IMU or the IMU stream has a gap in that interval. The covariance at a stamp
is the convex combination of its two frames' (so it lies between theirs; it is not propagated).
A stamp is certified only when both its frames are: a stamp between a certified and a bridged
frame is bridged, one inside a gap in the frames (a span longer than ``GAP_PERIODS`` frame
periods, e.g. scans dropped) is ``gap``, one outside the run's span ``outside``, and it is
never given a pose.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial.transform import Rotation

from paloc.core.trajectory import Trajectory
from paloc.export.imu_motion import imu_poses
from paloc.export.rig_frame import moved_covariance
from paloc.export.run_result import RunResult
from paloc.io.types import ImuData

GAP_PERIODS = 3.0  # frames further apart than this many median periods: a gap, no pose
IMU_GAP_PERIODS = 4.0  # IMU samples further apart than this many median periods: no IMU
ON_FRAME_S = 1e-6  # a stamp this close to a frame's is that frame's (float seconds at epoch
# scale carry 0.2 us)
_RANK = {"certified": 0, "unknown": 1, "bridged": 2, "lost": 3}


@dataclass
class Resampled:
    trajectory: Trajectory  # the stamps that have a pose (not outside, not in a gap)
    covariance: np.ndarray | None  # (M, 6, 6), gtsam order [rot, trans], the sensor's frame
    status: np.ndarray  # (M,) certified / bridged / lost / unknown
    motion: np.ndarray  # (M,) "imu" or "interpolated" (how the pose between frames was made)
    dropped: dict[str, int]  # stamps without a pose: outside the run's span, inside gaps

    @property
    def certified_share(self) -> float:
        return float(np.mean(self.status == "certified")) if len(self.status) else 0.0


def resample(
    run: RunResult,
    stamps: np.ndarray,
    imu: ImuData | None = None,
    T_imu_sensor: np.ndarray | None = None,
) -> Resampled:
    """The run's poses (of the sensor ``T_imu_sensor``, default the IMU) at ``stamps``."""
    traj = run.trajectory
    t = traj.timestamps
    stamps = np.sort(np.asarray(stamps, dtype=np.float64).reshape(-1))
    inside = (stamps >= t[0]) & (stamps <= t[-1])
    k = np.clip(np.searchsorted(t, stamps, side="right") - 1, 0, len(t) - 2)
    span = np.diff(t)
    gap = span > GAP_PERIODS * np.median(span)
    at_start = np.abs(stamps - t[k]) <= ON_FRAME_S
    at_end = np.abs(stamps - t[k + 1]) <= ON_FRAME_S
    on_frame = at_start | at_end
    in_gap = inside & gap[k] & ~on_frame
    keep = inside & ~in_gap
    q, k, at_start, at_end = stamps[keep], k[keep], at_start[keep], at_end[keep]

    s = (q - t[k]) / span[k]
    linear = traj.interpolate(q)
    R, p = linear.rotations, linear.positions.copy()
    motion = np.full(len(q), "interpolated", dtype=object)
    if imu is not None and len(imu) >= 2:
        usable = _imu_covers(imu, t)[k]
        if usable.any():
            R_imu, p_imu = imu_poses(
                t, traj.rotations, traj.positions, imu.t, imu.acc, imu.gyr, q[usable]
            )
            quat = R.as_quat()
            quat[usable] = R_imu.as_quat()
            R = Rotation.from_quat(quat)
            p[usable] = p_imu
            motion[usable] = "imu"

    status = _stamp_status(run.status, k, at_start, at_end)
    covariance = None
    if run.covariance is not None:
        covariance = (1 - s)[:, None, None] * run.covariance[k] + s[:, None, None] * run.covariance[
            k + 1
        ]
    if T_imu_sensor is not None and not np.array_equal(T_imu_sensor, np.eye(4)):
        Tq = np.tile(np.eye(4), (len(q), 1, 1))
        Tq[:, :3, :3], Tq[:, :3, 3] = R.as_matrix(), p
        out = Trajectory.from_matrices(q, Tq @ T_imu_sensor)
        if covariance is not None:
            covariance = moved_covariance(covariance, T_imu_sensor)
    else:
        out = Trajectory(q, p, R.as_quat())
    dropped = {"outside": int((~inside).sum()), "gap": int(in_gap.sum())}
    return Resampled(out, covariance, status, motion, dropped)


def _stamp_status(
    frame_status: np.ndarray, k: np.ndarray, at_start: np.ndarray, at_end: np.ndarray
) -> np.ndarray:
    """A stamp on a frame has that frame's status; between two, the worse of theirs."""
    a, b = frame_status[k], frame_status[k + 1]
    worse = np.where([_RANK[x] >= _RANK[y] for x, y in zip(a, b, strict=True)], a, b)
    return np.where(at_start, a, np.where(at_end, b, worse)).astype(object)


def _imu_covers(imu: ImuData, frame_t: np.ndarray) -> np.ndarray:
    """(N-1,) whether the IMU samples each frame interval without a gap (a wait for the next
    sample longer than ``IMU_GAP_PERIODS`` periods; before the first sample and after the
    last count as gaps)."""
    limit = IMU_GAP_PERIODS * float(np.median(np.diff(imu.t)))
    edges = np.concatenate([[-np.inf], imu.t, [np.inf]])
    bad = np.flatnonzero(np.diff(edges) > limit)
    bad_start, bad_end = edges[bad], edges[bad + 1]  # disjoint, sorted
    j = np.searchsorted(bad_end, frame_t[:-1], side="right")  # first gap ending after t_k
    hit = j < len(bad)
    hit[hit] = bad_start[j[hit]] < frame_t[1:][hit]
    return ~hit
