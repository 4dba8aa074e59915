"""Each frame's share of the assembled map, kept on disk until the poses are final.

The map is assembled after the batch pass, at the final poses, so every frame's points wait
until the end: up to 8000 float32 points a frame is 1.7 GB for a 30-minute sequence. They go
to an anonymous temporary file instead (deleted when closed, or when the process dies), and
the map is merged from it a chunk of frames at a time: memory stays flat in the length of
the sequence.

A frame's share (``map_share``: the deskewed sweep's voxel centroids) may be computed
elsewhere, by the front-end process, which mostly waits: it is then appended as pending and
written, in frame order, once it has come.
"""

from __future__ import annotations

import tempfile
from collections import deque
from collections.abc import Iterator
from typing import Protocol

import numpy as np

from paloc.core.arrays import FloatArray


def map_share(points: np.ndarray, voxel: float, max_points: int) -> np.ndarray:
    """A frame's share of the assembled map: its voxel centroids, float32, evenly thinned to
    ``max_points`` (bounded memory)."""
    import small_gicp

    cloud = small_gicp.voxelgrid_sampling(np.asarray(points, dtype=np.float64), voxel)
    kept = np.asarray(cloud.points())[:, :3].astype(np.float32)
    if len(kept) > max_points:
        kept = kept[np.linspace(0, len(kept) - 1, max_points).astype(np.int64)]
    return kept


class PendingCloud(Protocol):
    """A cloud being computed elsewhere."""

    def ready(self) -> bool: ...

    def get(self) -> np.ndarray: ...


class FrameClouds:
    """Append-only store of per-frame float32 (n, 3) clouds in a temporary file."""

    def __init__(self) -> None:
        self._file = tempfile.TemporaryFile(prefix="paloc-frame-clouds-")  # noqa: SIM115 - lives with the track
        self._counts: list[int] = []
        self._waiting: deque[np.ndarray | PendingCloud] = deque()

    def append(self, cloud: np.ndarray | PendingCloud) -> None:
        """The next frame's cloud, or one still pending (written when it and every earlier one
        have come)."""
        if isinstance(cloud, np.ndarray) and not self._waiting:
            self._write(cloud)
        else:
            self._waiting.append(cloud)
            self.settle()

    def settle(self, wait: bool = False) -> None:
        """Write the pending clouds that have come, in order (all of them with ``wait``)."""
        while self._waiting:
            first = self._waiting[0]
            if isinstance(first, np.ndarray):
                self._write(first)
            elif wait or first.ready():
                self._write(first.get())
            else:
                return
            self._waiting.popleft()

    def _write(self, cloud: np.ndarray) -> None:
        pts = np.ascontiguousarray(cloud, dtype="<f4").reshape(-1, 3)
        self._file.write(pts.tobytes())
        self._counts.append(len(pts))

    def __len__(self) -> int:
        return len(self._counts) + len(self._waiting)

    def chunks(self, frames: int = 500) -> Iterator[tuple[int, list[np.ndarray]]]:
        """(first frame, the clouds of up to ``frames`` frames), in order."""
        self.settle(wait=True)
        self._file.flush()
        self._file.seek(0)
        for first in range(0, len(self._counts), frames):
            counts = self._counts[first : first + frames]
            flat = np.fromfile(self._file, dtype="<f4", count=3 * sum(counts)).reshape(-1, 3)
            ends = np.cumsum(counts)
            yield first, np.split(flat, ends[:-1])
        self._file.seek(0, 2)  # appending again continues at the end

    def close(self) -> None:
        self._file.close()


class VoxelMerge:
    """Centroids of points per voxel, accumulated over chunks: the same map as one voxel grid
    over all the points at once, without holding them all."""

    def __init__(self, voxel: float):
        self.voxel = voxel
        self.keys = np.zeros(0, np.int64)
        self.sums = np.zeros((0, 3))
        self.counts = np.zeros(0, np.int64)

    def add(self, points: FloatArray) -> None:
        pts = np.asarray(points, dtype=np.float64).reshape(-1, 3)
        cells = np.floor(pts / self.voxel).astype(np.int64) + (1 << 20)  # 21 bits per axis
        inside = np.all((cells >= 0) & (cells < (1 << 21)), axis=1)
        cells, pts = cells[inside], pts[inside]
        key = (cells[:, 0] << 42) | (cells[:, 1] << 21) | cells[:, 2]
        unique, inverse = np.unique(np.concatenate([self.keys, key]), return_inverse=True)
        old, new = inverse[: len(self.keys)], inverse[len(self.keys) :]
        sums, counts = np.zeros((len(unique), 3)), np.zeros(len(unique), np.int64)
        sums[old], counts[old] = self.sums, self.counts  # the old keys are distinct
        for axis in range(3):
            sums[:, axis] += np.bincount(new, weights=pts[:, axis], minlength=len(unique))
        counts += np.bincount(new, minlength=len(unique))
        self.keys, self.sums, self.counts = unique, sums, counts

    def centroids(self) -> FloatArray:
        return self.sums / self.counts[:, None]
