"""The run's own scan of the frame being shown, at that frame's pose (``scans.npz``).

The engine keeps a thinned sample of each frame's deskewed scan (body frame, the frame's share
of the assembled map); placed at the generated pose it should lie on the prior map, so a scan
that floats off it shows where the ground truth is off. One point cloud of a fixed size is
sent once and only its points change with the frame (shorter scans are padded with their
first point), so a step of the playback re-sends about 12 kB.
"""

from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation

from paloc.viewer import palette
from paloc.viewer.run_outputs import FrameScans

POINT_SIZE = 0.05  # m: a little larger than the map's points, which it lies on


class CurrentScan:
    """``show(k)`` moves the overlay to the latest sampled frame at or before pose ``k``."""

    def __init__(
        self,
        scene,
        scans: FrameScans,
        positions: np.ndarray,
        quaternions: np.ndarray,
        ceiling: float | None = None,
    ):
        """``positions``: drawn (origin subtracted); ``quaternions``: xyzw, one per pose;
        ``ceiling``: drawn z above which a scan's points are not shown (as the map's)."""
        self.scans, self.positions, self.ceiling = scans, positions, ceiling
        self.rotations = Rotation.from_quat(quaternions)
        self.size = int(np.diff(scans.offsets).max()) if len(scans.frames) else 0
        self.frame = -2
        self.handle = scene.add_point_cloud(
            "/current_scan",
            np.zeros((max(self.size, 1), 3), np.float32),
            np.tile(np.array(palette.CURRENT_SCAN, np.uint8), (max(self.size, 1), 1)),
            point_size=POINT_SIZE,
            precision="float32",
            point_shading="flat",
            visible=False,
        )

    def points_at(self, frame: int, body: np.ndarray) -> np.ndarray:
        """The scan of ``frame`` placed at its pose, padded to the overlay's size."""
        placed = self.rotations[frame].apply(body) + self.positions[frame]
        if self.ceiling is not None:
            placed = placed[placed[:, 2] <= self.ceiling]
        if not len(placed):
            placed = self.positions[frame][None]
        out = np.empty((self.size, 3), np.float32)
        out[: len(placed)] = placed
        out[len(placed) :] = placed[0]
        return out

    def show(self, k: int) -> None:
        frame, body = self.scans.at(k)
        if frame == self.frame:
            return
        self.frame = frame
        if frame < 0 or not len(body):
            self.handle.visible = False
            return
        self.handle.points = self.points_at(frame, body)
        self.handle.visible = True
