"""The data that flows from the readers into the engine.

Conventions (the whole project relies on them):
- times are seconds as float64; ``Scan.stamp`` is the header stamp of the sweep, taken as the
  sweep start, and ``Scan.times`` are per-point offsets from it (normally in [0, sweep period]);
- points are in the LiDAR frame, finite and not (0, 0, 0) (missing returns); ``ImuData`` is
  in the IMU (= body) frame, with accelerometer in m/s^2 (specific force, +9.81 up when level
  and still; readers convert IMUs that report g) and gyro in rad/s.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np


@dataclass
class Scan:
    stamp: float
    points: np.ndarray  # (N, 3) float32 or float64, LiDAR frame
    times: np.ndarray  # (N,) float64 seconds relative to ``stamp``
    intensity: np.ndarray | None = None  # (N,) float32
    ring: np.ndarray | None = None  # (N,) uint16
    dropped: int = 0  # points removed while decoding: non-finite or at (0, 0, 0)
    dropped_zero: int = 0  # of which at (0, 0, 0), the missing-return marker of some drivers
    time_field: str | None = None  # source field of the per-point time; None if synthesised

    def __len__(self) -> int:
        return int(self.points.shape[0])


@dataclass
class ImuData:
    t: np.ndarray  # (M,) float64 absolute seconds
    acc: np.ndarray  # (M, 3) float64 m/s^2
    gyr: np.ndarray  # (M, 3) float64 rad/s

    def __len__(self) -> int:
        return int(self.t.shape[0])

    def window(self, t0: float, t1: float) -> ImuData:
        """Samples with t0 <= t < t1 (a view, no copy)."""
        i0, i1 = np.searchsorted(self.t, [t0, t1], side="left")
        return ImuData(self.t[i0:i1], self.acc[i0:i1], self.gyr[i0:i1])

    @staticmethod
    def empty() -> ImuData:
        return ImuData(np.zeros(0), np.zeros((0, 3)), np.zeros((0, 3)))


@dataclass
class TopicInfo:
    name: str
    msgtype: str
    count: int
    rate_hz: float | None
    extra: dict = field(default_factory=dict)
