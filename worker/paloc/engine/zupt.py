"""Zero-velocity detection: IMU statistics and front-end motion must both say "still".

Either source alone misleads: the IMU is quiet on a smooth constant-velocity glide, and
odometry drifts by millimetres when the scene is dynamic. A frame is stationary when the
specific-force magnitude and the gyro are quiet over the frame interval AND the odometry moved
less than a few mm / mrad. Without an IMU the odometry test decides alone.
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from paloc.core.arrays import FloatArray
from paloc.engine.config import ZuptConfig
from paloc.io.types import ImuData

if TYPE_CHECKING:
    from paloc.engine.map_factor import MapMatch


@dataclass
class ZuptDecision:
    stationary: bool
    imu_still: bool | None  # None: no IMU samples in the interval
    odom_still: bool
    acc_mean: FloatArray | None  # mean specific force (body) over the interval, for NG


def detect(
    cfg: ZuptConfig, imu: ImuData | None, delta: FloatArray | None, free: FloatArray | None = None
) -> ZuptDecision:
    """``imu``: samples of the frame interval; ``delta``: odometry relative pose (4x4; None
    when unknown, e.g. right after a front-end restart: then not still); ``free`` (6, d):
    tangent directions where this scan is degenerate. The front end slides along those even
    when still, so its motion is only tested in the other directions."""
    import gtsam

    if delta is None:
        return ZuptDecision(False, None, False, None)
    xi = gtsam.Pose3.Logmap(gtsam.Pose3(delta))
    if free is not None and free.size:
        U, sv, _ = np.linalg.svd(free, full_matrices=False)
        Q = U[:, sv > 1e-3 * sv.max()]  # the span; near-parallel columns count once
        xi = xi - Q @ (Q.T @ xi)
    rot = float(np.linalg.norm(xi[:3]))
    trans = float(np.linalg.norm(xi[3:]))
    odom_still = trans < cfg.odom_trans and rot < cfg.odom_rot
    imu_still = None
    acc_mean = None
    if imu is not None and len(imu) >= 3:
        acc_norm = np.linalg.norm(imu.acc, axis=1)
        gyr_norm = np.linalg.norm(imu.gyr, axis=1)
        imu_still = bool(
            acc_norm.std() < cfg.acc_std
            and gyr_norm.mean() < cfg.gyr_mean
            and imu.gyr.std(axis=0).max() < cfg.gyr_std
        )
        acc_mean = imu.acc.mean(axis=0)
    stationary = cfg.enabled and odom_still and (imu_still is None or imu_still)
    return ZuptDecision(stationary, imu_still, odom_still, acc_mean)


class StopTracker:
    """Zero-velocity factors only for the interior of a still run: ``margin`` frames are
    trimmed at both ends.

    The IMU cannot tell a slow, smooth start or stop from standing still: a horizontal
    acceleration changes |a| only to second order (0.8 m/s^2 moves it by 0.04 m/s^2), and the
    odometry moves less than its own jitter. Runs detected as still therefore spill 1-3 frames
    into the motion on both sides (at 5-13 cm/s in the simulated stops). A 1 mm/s zero-velocity
    factor there pins a moving state; the IMU chain then carries that velocity error through
    the next stretch the map cannot observe (a corridor: 15 cm). Trimming also drops isolated
    detections (a run shorter than 2 margin + 1 frames gets no factor), and since a frame is
    released only once ``margin`` still frames follow it, the end of a stop is never in doubt.
    """

    def __init__(self, margin: int):
        self.margin = max(int(margin), 0)
        self.length = 0  # frames in the current still run
        self.recent: deque[tuple[int, ZuptDecision]] = deque(maxlen=self.margin + 1)

    def push(self, k: int, decision: ZuptDecision) -> list[tuple[int, ZuptDecision]]:
        """Frames (index, decision) that get ZV/NM/NG now (at most one per call): the frame
        ``margin`` frames back, once it has ``margin`` still frames before it too."""
        if not decision.stationary:
            self.length = 0
            self.recent.clear()
            return []
        self.length += 1
        self.recent.append((k, decision))
        return [self.recent[0]] if self.length >= 2 * self.margin + 1 else []


def weak_map_directions(m: MapMatch, char_length: float, ratio: float) -> FloatArray:
    """(6, d) tangent directions the map factor ``m`` measures poorly (or not at all):
    information below ``ratio`` of its strongest, rotation scaled by ``char_length``."""
    scale = np.array([char_length] * 3 + [1.0] * 3)  # rotation in metres
    assert m.information is not None  # a registration that was not skipped
    lam, U = np.linalg.eigh(m.information / np.outer(scale, scale))
    weak: FloatArray = U[:, lam < ratio * lam.max()] / scale[:, None]
    return weak


def frame_motion(
    m: MapMatch | None,
    m_prev: MapMatch | None,
    odom_delta: FloatArray | None,
    char_length: float,
    cfg: ZuptConfig,
) -> tuple[FloatArray | None, FloatArray | None]:
    """Relative pose since the previous frame for the stillness test, and the tangent
    directions (6, d) to leave out of it: the map factor's where both frames have one
    (directions weak in either frame left out), else the front end's (this frame's free ones).

    Standing still in a corridor, KISS-ICP's frame-to-frame pose jitters by up to 3 mrad of
    roll and 1 cm of height (a 32-beam sensor, 0.5 m voxels), so the odometry test missed most
    of a 3 s stop and the velocity error it should have removed grew the position error by
    1.4 cm/s. The map registrations jitter by ~0.3 mrad and ~1 mm in the directions they
    constrain well. Near the end of the passage the position along it is barely observable,
    its measurement jitters by 1 cm, and the factor flips between full and partial: left in,
    it cut the start stop of corridor/quadruped/os1-32 down to 4 of 30 frames.
    """
    free = m.free_directions if m is not None else None
    if m is None or m_prev is None or m.mode == "skipped" or m_prev.mode == "skipped":
        return odom_delta, free
    ratio = cfg.still_weak_ratio
    weak = np.hstack([weak_map_directions(f, char_length, ratio) for f in (m, m_prev)])
    return np.linalg.inv(m_prev.T) @ m.T, weak if weak.size else None
