"""Simulated sweeps: exact geometry with per-point motion distortion, layouts, degeneracy."""

from __future__ import annotations

import numpy as np
import pytest

from paloc.sim.lidar import LidarSimulator
from paloc.sim.lidar_models import MODELS, get_model
from paloc.sim.point_layouts import LAYOUTS, TIME_FIELDS
from paloc.sim.scenes import build_scene
from paloc.sim.simulate import SimConfig, build_trajectory, extrinsic_matrix, simulate_sequence


def _cloud_points(cloud, layout, stamp_abs):
    """xyz (LiDAR frame) and seconds after the header stamp, as a reader would decode them."""
    c = cloud.reshape(-1)
    c = c[np.isfinite(c["x"])]
    xyz = np.stack([c["x"], c["y"], c["z"]], axis=1).astype(np.float64)
    field, unit, ref = TIME_FIELDS[layout]
    t = c[field].astype(np.float64)
    if unit == "ns":
        t = t * 1e-9
    if ref == "absolute":
        t = t - stamp_abs
    return xyz, t


def _to_world(traj, T_bl, t_rel, xyz):
    R, p = traj.pose(t_rel)
    Rl = R @ T_bl[:3, :3]
    pl = p + np.einsum("nij,j->ni", R, T_bl[:3, 3])
    return np.einsum("nij,nj->ni", Rl, xyz) + pl


def _setup(scene="mcr", lidar="vlp16", platform="handheld", seconds=10.0, **kw):
    cfg = SimConfig(scene=scene, lidar=lidar, platform=platform, seconds=seconds, **kw)
    sc = build_scene(scene)
    traj, _ = build_trajectory(cfg, sc)
    T = extrinsic_matrix(cfg.extrinsic_xyz, cfg.extrinsic_rpy_deg)
    return cfg, sc, traj, T


@pytest.mark.parametrize("lidar", ["vlp16", "os1-32", "hesai"])
def test_noiseless_points_lie_on_surfaces(lidar):
    cfg, sc, traj, T = _setup(lidar=lidar, seconds=10.0)
    rc = sc.raycaster("world")
    model = get_model(lidar)
    sim = LidarSimulator(model, rc, traj, T, range_noise=0.0, dropout=0.0)
    start = 1_700_000_000.0
    moving = 0
    for k in (5, 38, 45, 92):  # still, walking, walking, slowing down
        stamp = 0.1 * k
        sw = sim.sweep(stamp, k, stamp_abs=start + stamp)
        xyz, t = _cloud_points(sw.cloud, model.layout, start + stamp)
        assert len(xyz) > 0.5 * model.beams * model.columns
        assert t.min() >= 0.0 and t.max() < 0.1
        w = _to_world(traj, T, stamp + t, xyz)
        d = rc.distance(w)
        assert d.max() < 1e-3, f"sweep {k}: point {d.argmax()} is {d.max():.2e} m off"
        # ignoring the motion during the sweep puts points off the surfaces while walking
        w0 = _to_world(traj, T, np.full(len(t), stamp), xyz)
        moving += np.percentile(rc.distance(w0, exact=False), 99) > 0.02
    assert moving >= 2


def test_t_imu_lidar_is_not_identity():
    cfg = SimConfig()
    T = extrinsic_matrix(cfg.extrinsic_xyz, cfg.extrinsic_rpy_deg)
    np.testing.assert_allclose(T[:3, 3], [-0.0369, 0.0079, -0.0228])
    assert 0.001 < np.arccos((np.trace(T[:3, :3]) - 1) / 2) < 0.1


def test_organized_ouster_cloud_has_nan_non_returns():
    cfg, sc, traj, T = _setup(scene="campus", lidar="os1-64", seconds=8.0)
    model = get_model("os1-64", 512)
    sim = LidarSimulator(model, sc.raycaster("world"), traj, T, range_noise=0.03, dropout=0.05)
    sw = sim.sweep(0.0, 0)
    c = sw.cloud
    assert c.shape == (64, 512) and c.dtype == LAYOUTS["ouster"]
    bad = ~np.isfinite(c["x"])
    assert bad.any() and (~bad).any()
    assert np.all(c["range"][bad] == 0) and np.all(c["range"][~bad] > 0)
    assert np.all(c["ring"] == np.arange(64)[:, None])
    assert np.all(c["t"] == c["t"][:1])  # one time per column
    np.testing.assert_array_equal(c["t"][0], np.rint(np.arange(512) * 0.1 / 512 * 1e9))
    # row 0 is the top beam
    el_top = np.degrees(np.arcsin(c["z"][0][~bad[0]] / (c["range"][0][~bad[0]] / 1000.0)))
    assert np.all(np.abs(el_top - 22.5) < 0.2)


def test_velodyne_firing_order_and_rings():
    cfg, sc, traj, T = _setup(lidar="vlp16", seconds=8.0)
    model = get_model("vlp16")
    sim = LidarSimulator(model, sc.raycaster("world"), traj, T, range_noise=0.0, dropout=0.0)
    c = sim.sweep(0.0, 0).cloud
    assert c.ndim == 1 and c.dtype.itemsize == 22
    assert np.all(np.diff(c["time"]) >= 0)  # firing order
    el = np.degrees(np.arctan2(c["z"], np.hypot(c["x"], c["y"])))
    for ring in (0, 7, 15):
        assert abs(np.median(el[c["ring"] == ring]) - (-15 + 2 * ring)) < 0.05


def test_range_noise_and_dropout():
    cfg, sc, traj, T = _setup(seconds=8.0)
    rc = sc.raycaster("world")
    model = get_model("vlp16")
    exact = LidarSimulator(model, rc, traj, T, range_noise=0.0, dropout=0.0).sweep(0.5, 5)
    noisy = LidarSimulator(model, rc, traj, T, range_noise=0.03, dropout=0.05).sweep(0.5, 5)
    assert 0.9 < noisy.valid.sum() / exact.valid.sum() < 0.97
    both = exact.valid & noisy.valid
    r_e = np.linalg.norm(exact.xyz, axis=1)
    r_n = np.linalg.norm(noisy.xyz, axis=1)
    # xyz are listed in firing order over the valid rays: map both to the (column, laser) grid
    grid_e = np.full(exact.valid.T.shape, np.nan)
    grid_e[exact.valid.T] = r_e
    grid_n = np.full(noisy.valid.T.shape, np.nan)
    grid_n[noisy.valid.T] = r_n
    diff = (grid_n - grid_e)[both.T]
    assert abs(diff.std() - 0.03) < 0.003 and abs(diff.mean()) < 0.003


def test_corridor_middle_is_exactly_degenerate():
    sc = build_scene("corridor")
    rc = sc.raycaster("world")
    x, y, z = sc.degenerate_point
    for name in ("os1-128", "vlp16", "hesai"):
        m = MODELS[name]
        el = np.deg2rad(np.asarray(m.elevations_deg))[:, None]
        az = np.linspace(0, 2 * np.pi, 2048, endpoint=False)[None, :]
        d = np.stack(
            [np.cos(el) * np.cos(az), np.cos(el) * np.sin(az), np.sin(el) + 0 * az], axis=-1
        ).reshape(-1, 3)
        hit = rc.cast(np.broadcast_to([x, y, z], d.shape), d)
        ok = np.isfinite(hit["t_hit"]) & (hit["t_hit"] <= m.max_range)
        n = hit["normal"][ok]
        assert ok.sum() > 0.5 * len(d)
        assert np.abs(n[:, 0]).max() < 1e-6  # no surface constrains the passage axis
        H = n.T @ n  # point-to-plane translation information
        w = np.linalg.eigvalsh(H)
        assert w[0] < 1e-9 * w[-1] and np.abs(np.linalg.eigh(H)[1][:, 0])[0] > 0.999999
    # while the courtyards are not degenerate
    hit = rc.cast(np.broadcast_to([-6.0, 0.0, 1.35], d.shape), d)
    n = hit["normal"][np.isfinite(hit["t_hit"])]
    assert np.linalg.eigvalsh(n.T @ n)[0] > 0.01 * len(n)


def test_os1_128_sweeps_come_in_the_driver_layout():
    """(Its speed is measured by benchmarks/bench_simulate.py, not asserted here.)"""
    cfg, sc, traj, T = _setup(scene="mcr", lidar="os1-128", seconds=8.0)
    sim = LidarSimulator(get_model("os1-128", 1024), sc.raycaster("world"), traj, T)
    for k in range(3):
        c = sim.sweep(4.0 + 0.1 * k, 40 + k).cloud
        assert c.shape == (128, 1024)


def test_bag_clouds_match_layout(tmp_path):
    from rosbags.highlevel import AnyReader

    res = simulate_sequence(
        SimConfig(scene="mcr", lidar="os1-32", seconds=8.0, noiseless=True, write_map=False,
                  formats=["ros1", "mcap"]),
        tmp_path,
    )  # fmt: skip
    for key in ("bag_ros1", "bag_mcap"):
        with AnyReader([res.files[key]]) as reader:
            conns = [c for c in reader.connections if c.topic == "/os_cloud_node/points"]
            n = 0
            for conn, _, raw in reader.messages(connections=conns):
                msg = reader.deserialize(raw, conn.msgtype)
                assert (msg.height, msg.width, msg.point_step) == (32, 1024, 48)
                assert msg.header.frame_id == "os_sensor"
                names = [(f.name, f.offset, f.datatype) for f in msg.fields]
                assert names[:4] == [("x", 0, 7), ("y", 4, 7), ("z", 8, 7), ("intensity", 16, 7)]
                if n == 45:
                    cloud = np.frombuffer(bytes(msg.data), dtype=LAYOUTS["ouster"]).reshape(
                        32, 1024
                    )
                    stamp = msg.header.stamp.sec + msg.header.stamp.nanosec * 1e-9
                    xyz, t = _cloud_points(cloud, "ouster", stamp)
                    w = _to_world(res.trajectory, res.T_imu_lidar, res.rel(stamp) + t, xyz)
                    assert res.scene.raycaster("world").distance(w).max() < 1e-3
                n += 1
            assert n == 80


@pytest.mark.parametrize(("lidar", "fmt"), [("vlp16", "ros1"), ("hesai", "mcap")])
def test_project_reader_decodes_exact_points(tmp_path, lidar, fmt):
    """End to end through paloc.io: the decoded scans land on the mesh at their own times."""
    from paloc.io.bag_reader import SequenceReader

    res = simulate_sequence(
        SimConfig(scene="mcr", lidar=lidar, seconds=8.0, noiseless=True, write_map=False,
                  formats=[fmt]),
        tmp_path,
    )  # fmt: skip
    rc = res.scene.raycaster("world")
    with SequenceReader(res.files[f"bag_{fmt}"]) as reader:
        imu = reader.imu()
        np.testing.assert_array_equal(imu.acc, res.imu.acc)
        stamps = []
        for i, scan in enumerate(reader.scans()):
            stamps.append(scan.stamp)
            if i % 25:
                continue
            R, p = res.lidar_pose(scan.stamp + scan.times)
            w = np.einsum("nij,nj->ni", R, scan.points.astype(np.float64)) + p
            assert rc.distance(w).max() < 1e-3
    # float64 seconds near 1.7e9 resolve 2.4e-7 s
    np.testing.assert_allclose(stamps, res.scan_stamps_ns * 1e-9, atol=5e-7, rtol=0)
