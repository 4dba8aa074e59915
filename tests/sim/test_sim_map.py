"""The TLS prior map: world frame, ~3 mm noise, occlusion holes, the moved object, file formats."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial import cKDTree

from paloc.io.point_clouds import read_pcd_xyz
from paloc.sim.prior_map import station_rays, voxel_downsample
from paloc.sim.simulate import SimConfig, simulate_sequence


@pytest.fixture(scope="module")
def mcr_map(tmp_path_factory):
    out = tmp_path_factory.mktemp("map")
    cfg = SimConfig(scene="mcr", lidar="vlp16", seconds=8.0, write_bags=False, seed=1)
    return simulate_sequence(cfg, out)


def _in_box(p, box, grow=0.0):
    lo, hi = np.asarray(box[0]) - grow, np.asarray(box[1]) + grow
    return np.all((p >= lo) & (p <= hi), axis=1)


def test_map_files_and_resolution(mcr_map):
    res = mcr_map
    pts = read_pcd_xyz(res.files["map_pcd"])
    assert len(pts) == res.metadata["map"]["points"] > 100_000
    np.testing.assert_allclose(pts, res.map_points.astype(np.float32), atol=0)
    head = res.files["map_pcd"].read_bytes()[:300].decode("ascii", "replace")
    assert "DATA binary" in head and "FIELDS x y z" in head
    import open3d as o3d

    ply = np.asarray(o3d.io.read_point_cloud(str(res.files["map_ply"])).points)
    np.testing.assert_allclose(ply, pts, atol=1e-6)
    # one point per 2.5 cm voxel at most
    sub = pts[np.abs(pts[:, 0]) < 2.0]
    vox = np.floor(sub / 0.025).astype(np.int64)
    assert len(np.unique(vox, axis=0)) >= 0.95 * len(sub)
    nn = cKDTree(sub).query(sub[::10], k=2)[0][:, 1]
    assert np.median(nn) < 0.04


def test_map_lies_on_the_map_surfaces(mcr_map):
    res = mcr_map
    rc = res.scene.raycaster("map")
    d = rc.distance(res.map_points[::20])
    assert np.median(d) < 0.004  # sigma 3 mm, averaged per voxel
    assert np.percentile(d, 99) < 0.02


def test_moved_object_differs_between_map_and_world(mcr_map):
    res = mcr_map
    moved = res.metadata["moved_object"]
    pts = res.map_points
    world_box = moved["world"]["bbox"]
    map_box = moved["map"]["bbox"]
    above_floor = pts[:, 2] > 0.05
    # nothing where the object stands during the sequence (it was elsewhere at survey time)
    assert not np.any(_in_box(pts, world_box, grow=-0.02) & above_floor)
    # but its faces are in the map where it stood during the survey
    on_map_obj = _in_box(pts, map_box, grow=0.02) & above_floor
    assert on_map_obj.sum() > 200
    # and a LiDAR in the world sees it at its world place
    rc_world = res.scene.raycaster("world")
    names = rc_world.names
    assert any(n.startswith("moved:") for n in names)
    c = np.mean(np.asarray(world_box), axis=0)
    origin = np.array([4.0, -1.2, 1.3])
    hit = rc_world.cast(origin[None], ((c - origin) / np.linalg.norm(c - origin))[None])
    assert names[hit["geometry"][0]].startswith("moved:")


def test_map_has_occlusion_holes(mcr_map):
    res = mcr_map
    tree = cKDTree(res.map_points)
    # floor under the tables and behind furniture is not seen from any station
    g = np.mgrid[-6.8:6.8:0.05, -5.3:5.3:0.05].reshape(2, -1).T
    floor = np.column_stack([g, np.zeros(len(g))])
    d, _ = tree.query(floor, distance_upper_bound=0.08)
    missing = np.isinf(d).mean()
    assert 0.01 < missing < 0.5, missing


def test_voxel_downsample_is_deterministic():
    rng = np.random.default_rng(0)
    p = rng.random((10000, 3))
    a = voxel_downsample(p, 0.1)
    b = voxel_downsample(p[::-1].copy(), 0.1)
    assert len(a) == 1000
    np.testing.assert_allclose(a, b, atol=1e-12)
    assert station_rays(1.0).shape == (360 * 151, 3)
