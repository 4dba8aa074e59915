"""Each frame's share of the assembled map, kept on disk until the poses are final.

The map is assembled after the batch pass, at the final poses, so every frame's points wait
until the end: up to 8000 float32 points a frame is 1.7 GB for a 30-minute sequence. They go
to an anonymous temporary file instead (deleted when closed, or when the process dies), and
the map is merged from it a chunk of frames at a time: memory stays flat in the length of
the sequence.
"""

from __future__ import annotations

import tempfile
from collections.abc import Iterator

import numpy as np


class FrameClouds:
    """Append-only store of per-frame float32 (n, 3) clouds in a temporary file."""

    def __init__(self) -> None:
        self._file = tempfile.TemporaryFile(prefix="paloc-frame-clouds-")  # noqa: SIM115 - lives with the track
        self._counts: list[int] = []

    def append(self, cloud: np.ndarray) -> None:
        pts = np.ascontiguousarray(cloud, dtype="<f4").reshape(-1, 3)
        self._file.write(pts.tobytes())
        self._counts.append(len(pts))

    def __len__(self) -> int:
        return len(self._counts)

    def chunks(self, frames: int = 500) -> Iterator[tuple[int, list[np.ndarray]]]:
        """(first frame, the clouds of up to ``frames`` frames), in order."""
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

    def add(self, points: np.ndarray) -> None:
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

    def centroids(self) -> np.ndarray:
        return self.sums / self.counts[:, None]
