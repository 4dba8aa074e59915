"""Per-frame map clouds kept on disk and merged a chunk at a time (``engine.frame_clouds``)."""

from __future__ import annotations

import numpy as np
import small_gicp

from paloc.engine.frame_clouds import FrameClouds, VoxelMerge
from paloc.engine.outputs import assemble_map


def _sorted(points: np.ndarray) -> np.ndarray:
    return points[np.lexsort(points.T[::-1])]


def test_clouds_come_back_in_order_chunk_by_chunk():
    rng = np.random.default_rng(0)
    clouds = [rng.normal(size=(int(n), 3)).astype(np.float32) for n in rng.integers(0, 50, 23)]
    store = FrameClouds()
    for c in clouds[:10]:
        store.append(c)
    list(store.chunks(4))  # reading does not stop appending
    for c in clouds[10:]:
        store.append(c)
    got = [(first, part) for first, part in store.chunks(4)]
    assert [first for first, _ in got] == list(range(0, 23, 4)) and len(store) == 23
    flat = [c for _, part in got for c in part]
    assert all(np.array_equal(a, b) for a, b in zip(flat, clouds, strict=True))
    store.close()


def test_merging_in_chunks_gives_the_voxel_grid_of_all_points_at_once():
    rng = np.random.default_rng(1)
    points = rng.uniform(-5, 5, size=(30_000, 3))
    merge = VoxelMerge(0.5)
    for part in np.array_split(points, 7):
        merge.add(part)
    whole = np.asarray(small_gicp.voxelgrid_sampling(points, 0.5).points())[:, :3]
    assert merge.centroids().shape == whole.shape
    assert np.allclose(_sorted(merge.centroids()), _sorted(whole), atol=1e-9)


def test_the_assembled_map_places_each_frame_at_its_pose():
    wall = np.c_[
        np.zeros(400), np.repeat(np.arange(20) * 0.1, 20), np.tile(np.arange(20) * 0.1, 20)
    ]
    store = FrameClouds()
    poses = np.repeat(np.eye(4)[None], 3, axis=0)
    poses[:, 0, 3] = [1.0, 2.0, 3.0]  # three frames of the same wall, 1 m apart along x
    for _ in range(3):
        store.append(wall.astype(np.float32))
    merged = assemble_map(store, poses, 0.05)
    assert len(merged) == 3 * 400
    assert sorted(np.unique(np.round(merged[:, 0], 6))) == [1.0, 2.0, 3.0]


class _Later:
    """A cloud computed elsewhere, come once ``arrive()`` is called."""

    def __init__(self, cloud: np.ndarray):
        self.cloud, self.come, self.asked = cloud, False, 0

    def arrive(self) -> None:
        self.come = True

    def ready(self) -> bool:
        return self.come

    def get(self) -> np.ndarray:
        self.asked += 1
        return self.cloud


def test_pending_clouds_are_written_in_frame_order_when_they_come():
    clouds = [np.full((k + 1, 3), k, np.float32) for k in range(5)]
    later = {1: _Later(clouds[1]), 3: _Later(clouds[3])}
    store = FrameClouds()
    for k, cloud in enumerate(clouds):
        store.append(later.get(k, cloud))
    assert len(store) == 5
    later[3].arrive()  # the later one first: still behind frame 1
    store.settle()
    assert later[3].asked == 0
    later[1].arrive()
    store.settle()
    assert later[1].asked == later[3].asked == 1
    flat = [c for _, part in store.chunks(2) for c in part]
    assert all(np.array_equal(a, b) for a, b in zip(flat, clouds, strict=True))


def test_reading_the_clouds_waits_for_the_pending_ones():
    pending = _Later(np.ones((4, 3), np.float32))
    store = FrameClouds()
    store.append(np.zeros((2, 3), np.float32))
    store.append(pending)
    parts = [c for _, part in store.chunks() for c in part]  # get() even though not ready()
    assert [len(c) for c in parts] == [2, 4] and pending.asked == 1
