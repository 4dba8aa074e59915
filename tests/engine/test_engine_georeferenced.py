"""A georeferenced map: the same sequence against the same map shifted into UTM-like
coordinates gives the same trajectory and map, shifted, to 1 mm, with an automatic start and
with a given one (given in the shifted map's frame)."""

from __future__ import annotations

import json

import numpy as np
import open3d as o3d
import pytest

from paloc.engine.config_loader import load_config
from paloc.engine.pipeline import run
from paloc.eval.pose_error import relative, rotation_angle
from paloc.eval.sync import associate
from paloc.io.map_loader import load_map
from paloc.io.trajectory_io import read_tum

SHIFT = np.array([634_000.0, 5_185_000.0, 300.0])


@pytest.fixture(scope="module")
def maps(tmp_path_factory):
    """The shortest simulated sequence (3 s still, motion, 3 s still), its map, and that map
    shifted by SHIFT (float64 PCD)."""
    from paloc.sim.simulate import SimConfig, simulate_sequence

    out = tmp_path_factory.mktemp("geo") / "mcr"
    sim = SimConfig(scene="mcr", platform="handheld", lidar="vlp16", seconds=8, seed=4)
    simulate_sequence(sim, out)
    shifted = out / "map_utm.pcd"
    points = load_map(out / "map.pcd").points + SHIFT
    o3d.t.io.write_point_cloud(str(shifted), o3d.t.geometry.PointCloud(o3d.core.Tensor(points)))
    return out, shifted


def _cfg(seq, **over):
    meta = json.loads((seq / "metadata.json").read_text())["noise"]["imu"]
    imu = {"acc_noise": meta["acc_noise_density"], "gyr_noise": meta["gyro_noise_density"]}
    return load_config(None, "vlp16", {"imu": imu, **over})


def _same_shifted(plain_dir, geo_dir) -> None:
    plain, geo = read_tum(plain_dir / "trajectory.tum"), read_tum(geo_dir / "trajectory.tum")
    assert len(plain) == len(geo) > 5
    np.testing.assert_array_equal(plain.timestamps, geo.timestamps)
    np.testing.assert_allclose(geo.positions - SHIFT, plain.positions, atol=1e-3, rtol=0)
    R, _ = relative(
        plain.rotation_matrices(), plain.positions, geo.rotation_matrices(), geo.positions
    )
    assert rotation_angle(R).max() < 1e-5  # rad
    info = json.loads((geo_dir / "run.json").read_text())
    assert info["input"]["map_origin"] == SHIFT.tolist()
    plain_info = json.loads((plain_dir / "run.json").read_text())
    assert plain_info["input"]["map_origin"] == [0.0, 0.0, 0.0]
    np.testing.assert_allclose(
        np.asarray(info["initialisation"]["T"])[:3, 3] - SHIFT,
        np.asarray(plain_info["initialisation"]["T"])[:3, 3],
        atol=1e-3,
    )


@pytest.mark.slow
def test_shifted_map_gives_the_shifted_trajectory(maps, tmp_path):
    seq, shifted = maps
    cfg = _cfg(seq, input={"stop": 5.0})  # the start and 2 s of motion
    plain = run(seq / "sequence.bag", seq / "map.pcd", tmp_path / "plain", cfg)
    geo = run(seq / "sequence.bag", shifted, tmp_path / "geo", cfg)
    assert plain.run_info["initialisation"]["method"] == "automatic"
    _same_shifted(tmp_path / "plain", tmp_path / "geo")
    np.testing.assert_allclose(geo.poses[:, :3, 3] - SHIFT, plain.poses[:, :3, 3], atol=1e-3)
    # the assembled map is written in the map's frame, in float64 there
    plain_map, geo_map = (
        load_map(tmp_path / "plain" / "map.pcd"),
        load_map(tmp_path / "geo" / "map.pcd"),
    )
    assert geo_map.info.storage == "float64" and plain_map.info.storage == "float32"
    assert len(geo_map) == len(plain_map)
    np.testing.assert_allclose(
        np.sort(geo_map.points - SHIFT, axis=0), np.sort(plain_map.points, axis=0), atol=1e-3
    )
    # and it is accurate where the sequence was simulated: the GT frame is the plain map's
    pairs = associate(
        read_tum(seq / "gt_scans.tum"), read_tum(tmp_path / "geo" / "trajectory.tum"), max_diff=1e-6
    )
    err = np.linalg.norm(pairs.est.positions - SHIFT - pairs.ref.positions, axis=1)
    assert pairs.n_matched == len(plain.poses) and np.sqrt(np.mean(err**2)) < 0.03


@pytest.mark.slow
def test_given_start_in_the_shifted_map(maps, tmp_path):
    seq, shifted = maps
    gt0 = read_tum(seq / "gt_scans.tum").matrices()[0]
    T0 = gt0.copy()
    T0[:3, 3] += [0.2, -0.15, 0.05]  # a rough start, refined by the first scan
    cfg = _cfg(seq, input={"stop": 1.0})
    run(seq / "sequence.bag", seq / "map.pcd", tmp_path / "plain", cfg, initial_pose=T0)
    T0_utm = T0.copy()
    T0_utm[:3, 3] += SHIFT
    r = run(seq / "sequence.bag", shifted, tmp_path / "geo", cfg, initial_pose=T0_utm)
    assert r.run_info["initialisation"]["method"] == "given"
    _same_shifted(tmp_path / "plain", tmp_path / "geo")
