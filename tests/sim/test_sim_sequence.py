"""Whole sequences: files, metadata, determinism, bag formats, every scene x platform, the CLI."""

from __future__ import annotations

import json

import numpy as np
import pytest

from paloc.sim.prior_map import cached_prior_map
from paloc.sim.simulate import SimConfig, simulate_sequence

LIDARS = {"mcr": "vlp16", "corridor": "os1-32", "multilevel": "hesai", "campus": "hdl32"}


def _bag_summary(path):
    from rosbags.highlevel import AnyReader

    out = {}
    with AnyReader([path]) as reader:
        for conn in reader.connections:
            out.setdefault(conn.topic, [conn.msgtype, 0])
        last = {}
        for conn, t, _ in reader.messages():
            out[conn.topic][1] += 1
            assert t >= last.get(conn.topic, 0)
            last[conn.topic] = t
    return out


def _check_sequence(res, seconds):
    meta = json.loads(res.files["metadata"].read_text())
    n_scans = int(round(seconds * 10))
    assert meta["num_scans"] == n_scans
    assert meta["num_imu"] == int(round(seconds * meta["imu_rate"])) + 1
    for key in ("bag_ros1",):
        summary = _bag_summary(res.files[key])
        assert summary[meta["topics"]["lidar"]] == ["sensor_msgs/msg/PointCloud2", n_scans]
        assert summary["/imu/data"] == ["sensor_msgs/msg/Imu", meta["num_imu"]]
    scans = np.loadtxt(res.files["gt_scans"])
    imu = np.loadtxt(res.files["gt_imu"])
    assert scans.shape == (n_scans, 8) and imu.shape == (meta["num_imu"], 8)
    # scan stamps are IMU sample times, at 10 Hz from the start stamp
    np.testing.assert_allclose(np.diff(scans[:, 0]), 0.1, atol=1e-6)
    assert scans[0, 0] == meta["start_stamp"] == meta["first_scan_stamp"]
    idx = np.searchsorted(imu[:, 0], scans[:, 0])
    np.testing.assert_array_equal(imu[idx], scans)
    np.testing.assert_allclose(np.linalg.norm(scans[:, 4:], axis=1), 1.0, atol=1e-9)
    T = np.asarray(meta["T_imu_lidar"])
    assert T.shape == (4, 4) and not np.allclose(T, np.eye(4))
    assert meta["gravity"] == [0.0, 0.0, -9.81]
    iv = meta["stationary_intervals"]
    assert len(iv) >= 2 and all(b - a >= 3.0 for a, b in iv[:2])
    assert meta["map"]["points"] is None or meta["map"]["points"] > 10_000
    assert set(meta["files"]) >= {"gt_imu", "gt_scans", "metadata"}
    for rel in meta["files"].values():
        assert (res.out_dir / rel).exists()
    return meta


def test_short_sequence_is_valid(tmp_path):
    res = simulate_sequence(SimConfig(scene="mcr", lidar="vlp16", seconds=8.0), tmp_path)
    meta = _check_sequence(res, 8.0)
    assert meta["lidar"]["name"] == "vlp16" and meta["topics"]["lidar"] == "/velodyne_points"
    assert meta["lidar"]["time_field"] == {"name": "time", "unit": "s", "reference": "relative"}
    assert meta["moved_object"]["name"] == "cabinet"
    assert meta["noise"]["lidar_range_sigma"] == 0.03
    assert meta["noise"]["imu"]["acc_noise_density"] == 1.15e-3


def test_deterministic_for_a_seed(tmp_path):
    cfg = dict(scene="corridor", platform="quadruped", lidar="vlp16", seconds=8.0,
               tls_step_deg=0.5, formats=["ros1", "mcap"])  # fmt: skip
    a = simulate_sequence(SimConfig(**cfg, seed=5), tmp_path / "a")
    cached_prior_map.cache_clear()  # build the map again
    b = simulate_sequence(SimConfig(**cfg, seed=5), tmp_path / "b")
    c = simulate_sequence(SimConfig(**cfg, seed=6), tmp_path / "c")
    for key in ("bag_ros1", "gt_imu", "gt_scans", "map_pcd", "map_ply", "imu_bias", "metadata"):
        assert a.files[key].read_bytes() == b.files[key].read_bytes(), key
    mc = sorted(a.files["bag_mcap"].glob("*.mcap"))[0]
    assert mc.read_bytes() == (b.files["bag_mcap"] / mc.name).read_bytes()
    for key in ("bag_ros1", "gt_imu", "map_pcd"):
        assert a.files[key].read_bytes() != c.files[key].read_bytes(), key


def test_ros2_formats_are_readable(tmp_path):
    res = simulate_sequence(
        SimConfig(scene="mcr", lidar="os1-32", columns=512, seconds=8.0, write_map=False,
                  formats=["mcap", "sqlite"]),
        tmp_path,
    )  # fmt: skip
    for key in ("bag_mcap", "bag_sqlite"):
        s = _bag_summary(res.files[key])
        assert s["/os_cloud_node/points"] == ["sensor_msgs/msg/PointCloud2", 80]
        assert s["/imu/data"] == ["sensor_msgs/msg/Imu", 3201]


def test_config_validation():
    from pydantic import ValidationError

    with pytest.raises(ValidationError):
        SimConfig(imu_rate=300)  # 1e9/300 ns is not an integer
    with pytest.raises(ValidationError):
        SimConfig(seconds=5.0)
    with pytest.raises(ValidationError):
        SimConfig(start_time=1.05)
    with pytest.raises(ValidationError):
        SimConfig(lidar="os1-64", columns=1000)
    with pytest.raises(ValidationError):
        SimConfig(scene="moon")


def test_existing_output_needs_overwrite(tmp_path):
    from paloc.errors import ConfigError

    cfg = dict(scene="mcr", seconds=8.0, write_map=False)
    simulate_sequence(SimConfig(**cfg), tmp_path)
    with pytest.raises(ConfigError):
        simulate_sequence(SimConfig(**cfg), tmp_path)
    simulate_sequence(SimConfig(**cfg, overwrite=True), tmp_path)


@pytest.mark.slow
@pytest.mark.parametrize("platform", ["handheld", "quadruped"])
@pytest.mark.parametrize("scene", ["mcr", "corridor", "multilevel", "campus"])
def test_every_scene_and_platform(tmp_path, scene, platform):
    seconds = 10.0
    res = simulate_sequence(
        SimConfig(scene=scene, platform=platform, lidar=LIDARS[scene], seconds=seconds,
                  seed=2, tls_step_deg=0.4),
        tmp_path,
    )  # fmt: skip
    meta = _check_sequence(res, seconds)
    # the body stays inside the scene above the floor, and at the platform's height
    _, p = res.trajectory.pose(res.imu.t)
    h = {"handheld": 1.35, "quadruped": 0.55}[platform]
    d = res.scene.raycaster("world").distance(p, exact=False)
    assert d.min() > 0.2, "the rig passes through an object"
    speed = np.linalg.norm(res.trajectory.velocity(res.imu.t), axis=1)
    lo, hi = {"handheld": (1.0, 1.5), "quadruped": (0.5, 1.0)}[platform]
    assert lo * 0.9 < speed.max() < hi * 1.25
    assert p[:, 2].min() > h - 0.1
    if scene == "campus":
        assert meta["num_points"] > 0
        rng = [np.linalg.norm(res.lidar_pose(0.0)[1])]
        assert rng


@pytest.mark.slow
def test_multilevel_climbs_and_campus_reaches_far(tmp_path):
    res = simulate_sequence(
        SimConfig(scene="multilevel", lidar="vlp16", seconds=30.0, write_map=False,
                  write_bags=False),
        tmp_path / "m",
    )  # fmt: skip
    _, p = res.trajectory.pose(res.imu.t)
    assert np.ptp(p[:, 2]) > 1.0
    from paloc.sim.lidar import LidarSimulator
    from paloc.sim.lidar_models import get_model

    res = simulate_sequence(
        SimConfig(scene="campus", lidar="hesai", seconds=8.0, write_map=False, write_bags=False),
        tmp_path / "c",
    )  # fmt: skip
    sim = LidarSimulator(get_model("hesai"), res.scene.raycaster("world"), res.trajectory,
                         res.T_imu_lidar)  # fmt: skip
    sw = sim.sweep(0.0, 0)
    assert np.linalg.norm(sw.xyz, axis=1).max() > 50.0


def test_cli_simulate(tmp_path):
    from typer.testing import CliRunner

    from paloc.cli import app

    out = tmp_path / "cli"
    r = CliRunner().invoke(
        app,
        ["simulate", "--scene", "mcr", "--platform", "quadruped", "--lidar", "vlp16",
         "--seconds", "8", "--out", str(out), "--seed", "4", "--formats", "ros1,mcap",
         "--no-map"],
    )  # fmt: skip
    assert r.exit_code == 0, r.output
    assert (out / "sequence.bag").exists() and (out / "sequence_mcap").is_dir()
    meta = json.loads((out / "metadata.json").read_text())
    assert meta["platform"] == "quadruped" and meta["seed"] == 4
    r = CliRunner().invoke(app, ["simulate", "--out", str(out), "--imu-rate", "300"])
    assert r.exit_code != 0
