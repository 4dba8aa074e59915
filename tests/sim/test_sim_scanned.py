"""Scanned worlds: a mesh of real (here: synthetic, scanned) points as the world, the points as
the map; files, metadata, sweeps on the mesh and near the points, determinism, the route's
refusal, the cache, the CLI, and the real Ouster map."""

from __future__ import annotations

import hashlib
import json
import os
from pathlib import Path

import numpy as np
import pytest
from pydantic import ValidationError
from scipy.spatial import cKDTree

from paloc.errors import ConfigError
from paloc.io.point_clouds import read_pcd_xyz, write_ply
from paloc.sim.lidar import LidarSimulator
from paloc.sim.mesh_builder import Builder
from paloc.sim.point_layouts import TIME_FIELDS
from paloc.sim.prior_map import station_rays
from paloc.sim.raycaster import Raycaster
from paloc.sim.scanned.mesh_cache import mesh_cache_dir
from paloc.sim.scanned.world import prepare_scanned
from paloc.sim.scene_types import Scene
from paloc.sim.simulate import SimConfig, simulate_sequence
from paloc.sim.walk_path import PathSpec

REAL = Path(__file__).resolve().parents[2].parent / "shared" / "real" / "ouster-sdk-samples"
REAL_MAP = REAL / "OS-1-128_v2.3.0_1024x10_lb_n3_map-000.ply"
YARD_SCANNER = (0.4, 0.2, 1.8)


def _scan(parts, origin, step_deg: float, sigma: float, seed: int) -> np.ndarray:
    """Points a static scanner at ``origin`` sees of ``parts`` (range noise ``sigma``)."""
    scene = Scene("truth", "", parts, PathSpec(np.zeros((0, 2)), (0.0, 0.0)), [], 0.0, {})
    rc = Raycaster(scene, "world")
    d = station_rays(step_deg)
    o = np.broadcast_to(np.asarray(origin, dtype=np.float64), d.shape)
    r = rc.cast(o, d)["t_hit"]
    ok = np.isfinite(r) & (r > 0.5)
    r = r[ok] + np.random.default_rng(seed).normal(0.0, sigma, ok.sum())
    return o[ok] + d[ok] * r[:, None]


def _yard() -> list:
    """A walled yard 16 x 12 m (no roof) with a parked car, a pillar, a bin and a tree."""
    b = Builder()
    b.quad("ground", (-8, -6, 0), (8, -6, 0), (8, 6, 0), (-8, 6, 0))
    b.aabb("wall_n", (-8, 6, 0), (8, 6.2, 3), 0.7)
    b.aabb("wall_s", (-8, -6.2, 0), (8, -6, 3), 0.7)
    b.aabb("wall_e", (8, -6, 0), (8.2, 6, 3), 0.7)
    b.aabb("wall_w", (-8.2, -6, 0), (-8, 6, 3), 0.7)
    b.box("car", (3.0, -4.6, 0.75), (4.5, 1.8, 1.5), yaw=0.05)
    b.box("pillar", (-5.5, 3.5, 1.5), (0.5, 0.5, 3.0))
    b.box("bin", (6.0, 4.0, 0.5), (0.8, 0.8, 1.0), yaw=0.4)
    b.cylinder("trunk", (-5.0, -3.5, 0.0), 0.15, 2.2)
    b.blob("crown", (-5.0, -3.5, 3.0), 1.2)
    return b.parts


@pytest.fixture(scope="module")
def yard(tmp_path_factory):
    """(ply path, the true surfaces' parts): a noisy single scan of the yard, ~20 k points."""
    parts = _yard()
    pts = _scan(parts, YARD_SCANNER, 1.2, 0.01, 0)
    path = tmp_path_factory.mktemp("yard") / "yard.ply"
    write_ply(path, pts)
    return path, parts


def _cfg(ply: Path, **kw) -> SimConfig:
    base = dict(world="scanned", scan_map=ply, scan_origin=YARD_SCANNER, lidar="vlp16", seconds=8.0)
    return SimConfig(**{**base, **kw})


@pytest.fixture(scope="module")
def yard_seq(yard, tmp_path_factory):
    ply, _ = yard
    out = tmp_path_factory.mktemp("yard-seq")
    return simulate_sequence(_cfg(ply, seed=1, noiseless=True, scan_moved_object=True), out)


def _world_points(res, k: int) -> np.ndarray:
    """Sweep k's returns (noiseless) in the world frame, each from its own time's pose."""
    model = res.model
    sim = LidarSimulator(model, res.scene.raycaster("world"), res.trajectory, res.T_imu_lidar, 0, 0)
    sw = sim.sweep(0.1 * k, k)
    c = sw.cloud.reshape(-1)
    c = c[np.isfinite(c["x"])]
    xyz = np.stack([c["x"], c["y"], c["z"]], axis=1).astype(np.float64)
    field, unit, _ = TIME_FIELDS[model.layout]
    t = c[field].astype(np.float64) * (1e-9 if unit == "ns" else 1.0)
    R, p = res.trajectory.pose(0.1 * k + t)
    Rl = R @ res.T_imu_lidar[:3, :3]
    pl = p + np.einsum("nij,j->ni", R, res.T_imu_lidar[:3, 3])
    return np.einsum("nij,nj->ni", Rl, xyz) + pl


def test_scanned_sequence_files_and_metadata(yard, yard_seq):
    ply, _ = yard
    res, meta = yard_seq, yard_seq.metadata
    for key in ("bag_ros1", "gt_imu", "gt_scans", "imu_bias", "metadata", "map_pcd", "map_ply"):
        assert res.files[key].exists(), key
    assert meta["num_scans"] == 80 and meta["scene"] == "scanned"
    on_disk = json.loads(res.files["metadata"].read_text())
    assert on_disk == meta
    w = meta["world"]
    assert w["kind"] == "scanned" and meta["config"]["world"] == "scanned"
    assert "map_resolution" not in meta["config"] and "scene" not in meta["config"]
    assert w["source"]["file"] == "yard.ply"
    assert w["source"]["sha256"] == hashlib.sha256(ply.read_bytes()).hexdigest()
    mesh = w["mesh"]
    assert mesh["depth"] == 7 and mesh["density_quantile"] == 0.1
    assert mesh["scan_origin"] == list(YARD_SCANNER)
    assert mesh["triangles"] == sum(len(p.triangles) for p in res.scene.parts_in("map")) > 5000
    route = w["route"]
    assert 2.0 <= min(route["half_size"]) <= max(route["half_size"]) <= 8.0
    assert route["min_clearance_m"] is None or route["min_clearance_m"] >= 0.5
    assert route["length"] == pytest.approx(meta["trajectory"]["path_length"])
    # the map is the real points, voxel-averaged: not a simulated TLS scan
    src = np.asarray(w["source"]["bounds"])
    m = read_pcd_xyz(res.files["map_pcd"])
    assert len(m) == meta["map"]["points"] == w["map"]["points"] == len(res.map_points)
    assert meta["map"]["resolution"] == 0.03 and meta["map"]["tls_stations"] == []
    assert (m.min(axis=0) >= src[0] - 1e-3).all() and (m.max(axis=0) <= src[1] + 1e-3).all()
    # still at the start and in the middle, as on the fixed scenes
    iv = meta["stationary_intervals_relative"]
    assert len(iv) >= 2 and iv[0][0] == 0.0 and all(b - a >= 3.0 for a, b in iv[:2])


def test_body_walks_at_carrier_height_over_the_mesh_ground(yard_seq):
    res = yard_seq
    t = np.arange(0.0, 8.0, 0.1)
    _, p = res.trajectory.pose(t)
    truth_ground = 0.0  # the yard's ground plane
    above = p[:, 2] - truth_ground
    assert np.abs(above - 1.35).max() < 0.08  # handheld carrier height, gait and mesh error


def test_sweeps_lie_on_the_mesh_and_near_the_real_points(yard, yard_seq):
    ply, parts = yard
    res = yard_seq
    rc = res.scene.raycaster("world")
    truth = Raycaster(res.scene, "world", parts=parts)
    real = _read_ply(ply)
    source = cKDTree(real)
    spacing = np.median(source.query(real, k=2)[0][:, 1])  # of the real points, ~8 cm
    car = [p for p in res.scene.parts if p.name == "moved:car"]
    for k in (10, 35, 75):  # still, walking (leg 1: 3.1-4.0 s), walking (leg 2: 7.1-8 s)
        w = _world_points(res, k)
        assert len(w) > 10_000
        assert rc.distance(w, exact=False).max() < 1e-3  # on the mesh (float32 casting)
        if car:  # returns on the car are not near any real point
            lo, hi = np.asarray(res.metadata["world"]["moved_object"]["world"]["bbox"])
            w = w[~np.all((w >= lo - 0.01) & (w <= hi + 0.01), axis=1)]
        d, _ = source.query(w)
        assert np.median(d) < spacing, f"sweep {k}: median {np.median(d):.3f} m from the points"
        plane = _plane_distance(real, source, w)  # to the surface the nearest real points span
        assert np.median(plane) < 0.02, f"sweep {k}: median {np.median(plane):.3f} m off"
        # and the mesh follows the true surfaces the points were scanned from
        assert np.median(truth.distance(w, exact=False)) < 0.02


def _plane_distance(real: np.ndarray, tree: cKDTree, pts: np.ndarray, k: int = 10) -> np.ndarray:
    """Distance of each point to the plane of its k nearest real points."""
    _, idx = tree.query(pts, k=k)
    nb = real[idx]
    centre = nb.mean(axis=1)
    q = nb - centre[:, None]
    _, vec = np.linalg.eigh(np.einsum("nki,nkj->nij", q, q))
    return np.abs(np.einsum("ni,ni->n", pts - centre, vec[:, :, 0]))


def _read_ply(path: Path) -> np.ndarray:
    from paloc.io.map_loader import load_map

    return load_map(path).points


def test_moved_car_is_in_the_world_not_in_the_map(yard_seq):
    res = yard_seq
    moved = res.metadata["world"]["moved_object"]
    assert moved is not None and moved["name"] == "car" and moved["map"] is None
    assert moved["route_distance_m"] >= 1.0
    lo, hi = np.asarray(moved["world"]["bbox"])
    assert hi[2] - lo[2] == pytest.approx(1.5)
    m = res.map_points
    inside = np.all((m >= lo + [0, 0, 0.2]) & (m <= hi), axis=1)
    assert not inside.any()  # the map never saw it
    assert [p.where for p in res.scene.parts if p.name == "moved:car"] == ["world"]


def test_same_config_and_seed_same_bytes_with_the_mesh_rebuilt(yard, tmp_path, monkeypatch):
    ply, _ = yard
    outs = []
    for run in ("a", "b"):
        monkeypatch.setenv("PALOC_MAP_CACHE", str(tmp_path / f"cache-{run}"))  # built twice
        res = simulate_sequence(_cfg(ply, seed=4, seconds=7.5), tmp_path / run)
        assert res.timings["mesh_cached"] is False
        outs.append(res)
    a, b = outs
    for key in ("bag_ros1", "gt_imu", "gt_scans", "imu_bias", "map_pcd", "map_ply", "metadata"):
        assert a.files[key].read_bytes() == b.files[key].read_bytes(), key
    c = simulate_sequence(_cfg(ply, seed=5, seconds=7.5), tmp_path / "c")
    assert c.timings["mesh_cached"] is True  # the cache of run b
    assert c.metadata["world"]["mesh"] == a.metadata["world"]["mesh"]
    assert c.metadata["world"]["route"] != a.metadata["world"]["route"]


def test_mesh_cache_entry_is_reused_and_a_damaged_one_rebuilt(yard, tmp_path, monkeypatch):
    ply, _ = yard
    monkeypatch.setenv("PALOC_MAP_CACHE", str(tmp_path / "cache"))
    cfg = _cfg(ply, write_bags=False)
    first = prepare_scanned(cfg)
    again = prepare_scanned(cfg)
    assert not first.mesh.cached and again.mesh.cached
    np.testing.assert_array_equal(first.mesh.vertices, again.mesh.vertices)
    np.testing.assert_array_equal(first.mesh.triangles, again.mesh.triangles)
    assert first.loop.info == again.loop.info
    (entry,) = [e for e in mesh_cache_dir().iterdir() if e.is_dir()]
    np.save(entry / "triangles.npy", np.zeros((3, 3), dtype=np.int32))
    rebuilt = prepare_scanned(cfg)
    assert not rebuilt.mesh.cached
    np.testing.assert_array_equal(rebuilt.mesh.triangles, first.mesh.triangles)
    monkeypatch.setenv("PALOC_MAP_CACHE", "off")
    assert mesh_cache_dir() is None and not prepare_scanned(cfg).mesh.cached


def test_no_free_space_for_a_loop_is_a_config_error(tmp_path):
    b = Builder()
    b.room("closet", (-1.5, -1.5, 0.0), (1.5, 1.5, 2.5))  # no loop of >= 2 m radius fits
    pts = _scan(b.parts, (0.0, 0.0, 1.5), 2.0, 0.005, 1)
    write_ply(tmp_path / "closet.ply", pts)
    cfg = _cfg(tmp_path / "closet.ply", scan_origin=(0.0, 0.0, 1.5))
    with pytest.raises(ConfigError, match="no closed loop of 2-8 m around scan_origin"):
        simulate_sequence(cfg, tmp_path / "out")
    with pytest.raises(ConfigError, match="points within 60 m"):
        simulate_sequence(_cfg(tmp_path / "closet.ply", scan_origin=(500.0, 0, 0)), tmp_path / "o")


def test_config_validation(yard, tmp_path):
    ply, _ = yard
    with pytest.raises(ValidationError, match="needs scan_map"):
        SimConfig(world="scanned")
    with pytest.raises(ValidationError, match="are for world='scanned'"):
        SimConfig(scene="mcr", scan_map=ply)
    with pytest.raises(ValidationError, match="not for world='scanned'"):
        SimConfig(world="scanned", scan_map=ply, map_resolution=0.05)
    with pytest.raises(ValidationError, match="seconds must be"):
        SimConfig(world="scanned", scan_map=ply, seconds=5.0)
    # a fixed scene's metadata.config has none of the scanned fields
    cfg = SimConfig(seconds=7.5, write_bags=False, write_map=False)
    config = simulate_sequence(cfg, tmp_path).metadata["config"]
    assert not [k for k in config if k.startswith("scan_")] and "world" not in config


def test_cli_simulate_scanned(yard, tmp_path):
    from typer.testing import CliRunner

    from paloc.cli import app

    ply, _ = yard
    out = tmp_path / "cli"
    args = ["simulate", "--world", "scanned", "--scan-map", str(ply), "--scan-origin",
            "0.4,0.2,1.8", "--lidar", "vlp16", "--seconds", "7.5", "--scan-map-voxel", "0.05",
            "--out", str(out)]  # fmt: skip
    r = CliRunner().invoke(app, args)
    assert r.exit_code == 0, r.output
    meta = json.loads((out / "metadata.json").read_text())
    assert meta["world"]["kind"] == "scanned" and meta["map"]["resolution"] == 0.05
    assert meta["config"]["scan_origin"] == [0.4, 0.2, 1.8] and meta["lidar"]["name"] == "vlp16"
    assert (out / "sequence.bag").exists() and (out / "map.pcd").exists()
    r = CliRunner().invoke(app, [*args[:-2], "--scene", "mcr", "--out", str(tmp_path / "x")])
    assert r.exit_code != 0
    r = CliRunner().invoke(app, [*args[:5], "--scan-origin", "1,2", "--out", str(tmp_path / "y")])
    assert r.exit_code != 0


@pytest.mark.slow
def test_real_ouster_map_world(tmp_path):
    if not REAL_MAP.is_file():
        if os.environ.get("CI"):
            pytest.fail(f"{REAL_MAP} is missing (CI must have the real data)")
        pytest.skip(f"{REAL_MAP} is not here (the real Ouster samples)")
    cfg = SimConfig(world="scanned", scan_map=REAL_MAP, lidar="vlp16", seconds=8.0, seed=0)
    res = simulate_sequence(cfg, tmp_path)
    w = res.metadata["world"]
    assert w["source"]["file_points"] == 155_000 and w["source"]["points"] > 150_000
    assert 200_000 < w["mesh"]["triangles"] < 2_000_000
    assert min(w["route"]["half_size"]) >= 2.0 and max(w["route"]["half_size"]) <= 8.0
    assert 140_000 < res.metadata["map"]["points"] < 155_000
    # the vehicle's roof was 2.2 m above the road: the ground under the loop is near -2.2 m
    zlo, zhi = w["route"]["ground_z_range"]
    assert -2.6 < zlo <= zhi < -1.6
    m = res.map_points
    real = cKDTree(m)
    spacing = np.median(real.query(m, k=2)[0][:, 1])  # ~7 cm
    for k in (5, 35):
        pts = _world_points(res, k)
        d, _ = real.query(pts)
        assert len(pts) > 10_000 and np.median(d) < spacing, np.median(d)
        plane = _plane_distance(m, real, pts)
        assert np.median(plane) < 0.02, np.median(plane)  # measured 7 mm
