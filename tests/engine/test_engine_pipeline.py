"""End to end on a short simulated VLP-16 sequence: accuracy against the exact GT, outputs,
automatic initialisation from several start poses, and the bad-input paths."""

from __future__ import annotations

import json

import numpy as np
import pytest

from paloc.core.pose import parse_initial_pose
from paloc.engine.config_loader import load_config
from paloc.engine.initialization import DegenerateStartError, InitialisationError, initialise
from paloc.engine.pipeline import RunCancelledError, run
from paloc.engine.prior_map import PriorMap
from paloc.errors import ConfigError, InputFileError, PalocError
from paloc.io.map_loader import load_map
from paloc.io.trajectory_io import read_tum


@pytest.fixture(scope="module")
def seq(tmp_path_factory):
    from paloc.sim.simulate import SimConfig, simulate_sequence

    out = tmp_path_factory.mktemp("sim") / "mcr"
    simulate_sequence(
        SimConfig(
            scene="mcr", platform="handheld", lidar="vlp16", seconds=8, seed=3, map_resolution=0.05
        ),
        out,
    )
    return out


def _cfg(seq, **over):
    meta = json.loads((seq / "metadata.json").read_text())["noise"]["imu"]
    imu = {"acc_noise": meta["acc_noise_density"], "gyr_noise": meta["gyro_noise_density"]}
    return load_config(None, "vlp16", {"imu": imu, **over})


@pytest.fixture(scope="module")
def result(seq):
    return run(seq / "sequence.bag", seq / "map.pcd", seq / "out", _cfg(seq))


@pytest.mark.slow
def test_end_to_end_accuracy(seq, result):
    gt = read_tum(seq / "gt_scans.tum")
    est = read_tum(seq / "out" / "trajectory.tum")
    assert len(est) == len(gt) == result.frames
    assert np.allclose(est.timestamps, gt.timestamps)
    err = np.linalg.norm(est.positions - gt.positions, axis=1)
    assert np.sqrt(np.mean(err**2)) < 0.03, err.max()  # no alignment: map frame = GT frame


@pytest.mark.slow
def test_outputs_complete(seq, result):
    out = seq / "out"
    info = json.loads((out / "run.json").read_text())
    assert info["status"] == "finished"
    assert info["initialisation"]["method"] == "automatic"
    assert info["initialisation"]["fitness"] > 0.8
    assert info["config_hash"] == _cfg(seq).config_hash()
    assert info["input"]["T_imu_lidar_source"].endswith("metadata.json")
    cov = np.load(out / "covariance.npy")
    assert cov.shape == (result.frames, 6, 6)
    assert np.all(np.linalg.eigvalsh(cov) > 0)
    header = (out / "diagnostics.csv").read_text().splitlines()[0].split(",")
    for col in ("d_e", "s_x", "map_mode", "inliers", "ms_map", "stationary"):
        assert col in header
    assert (out / "map.pcd").stat().st_size > 1000
    _the_scans_lie_on_the_map(out, seq / "map.pcd", result.frames)
    assert len((out / "times.txt").read_text().split()) == result.frames
    assert not list(out.glob("*.partial*"))
    # the sequence starts still: ZUPT and the gravity factor must have fired
    assert info["factors"].get("zv", 0) > 5 and info["factors"].get("ng", 0) > 5
    g = np.asarray(info["gravity_estimate"])
    assert abs(np.linalg.norm(g) - 1) < 0.01 and g[2] < -0.99


def _the_scans_lie_on_the_map(out, map_path, frames: int) -> None:
    """scans.npz: every frame's own scan (thinned), which at its generated pose lies on the
    prior map (what the viewer's current-scan overlay shows)."""
    from scipy.spatial import cKDTree
    from scipy.spatial.transform import Rotation

    from paloc.io.map_loader import load_map
    from paloc.viewer.run_outputs import load_run

    run = load_run(out, map_path)
    assert run.scans is not None and list(run.scans.frames) == list(range(frames))
    assert np.diff(run.scans.offsets).max() <= 1000
    prior = cKDTree(load_map(map_path).points)
    for k in (0, frames // 2, frames - 1):
        frame, body = run.scans.at(k)
        R = Rotation.from_quat(run.trajectory.quaternions[frame]).as_matrix()
        placed = body @ R.T + run.trajectory.positions[frame]
        assert np.median(prior.query(placed)[0]) < 0.05, k


def _static_scan(scene, T, elev_deg, columns=900):
    """A motionless 360-degree scan from body pose T (body = LiDAR here), body frame."""
    el = np.deg2rad(np.asarray(elev_deg))[:, None]
    az = np.linspace(0, 2 * np.pi, columns, endpoint=False)[None, :]
    d = np.stack(
        [np.cos(el) * np.cos(az), np.cos(el) * np.sin(az), np.sin(el) + 0 * az], -1
    ).reshape(-1, 3)
    hit = scene.raycaster("world").cast(np.tile(T[:3, 3], (len(d), 1)), d @ T[:3, :3].T)
    ok = np.isfinite(hit["t_hit"]) & (hit["t_hit"] < 60) & (hit["t_hit"] > 0.5)
    return d[ok] * hit["t_hit"][ok, None]


@pytest.mark.slow
@pytest.mark.parametrize("height, starts", [(1.3, 3), (0.35, 2), (2.4, 2)])
def test_automatic_initialisation_from_several_start_poses(seq, height, starts):
    """Handheld, quadruped-low and mast-high carriers, no height configured: it comes from
    the scan's ground plane. 2.4 m up in this 14 x 11 m hall the 16 beams barely reach the
    floor (two rings, fewer points than a table top): the plane found may be a table's,
    and the start must be found all the same (searched again at every fallback height
    when nothing fits at the plane's)."""
    from paloc.sim.lidar_models import get_model
    from paloc.sim.scenes import build_scene
    from paloc.sim.walk_path import Path

    scene = build_scene("mcr")
    path = Path(scene.path)
    prior = PriorMap(load_map(seq / "map.pcd").points, 0.1)
    elev = get_model("vlp16").elevations_deg
    rng = np.random.default_rng(5)
    cfg = load_config(None, "vlp16").init
    assert cfg.height is None
    for s in np.linspace(0, path.length, starts, endpoint=False):
        at = path.at(s)
        yaw = float(at["heading"]) + rng.uniform(-np.pi, np.pi)
        T = np.eye(4)
        T[:3, :3] = [[np.cos(yaw), -np.sin(yaw), 0], [np.sin(yaw), np.cos(yaw), 0], [0, 0, 1]]
        T[:3, 3] = [at["x"], at["y"], float(at["z"]) + height]
        scan = _static_scan(scene, T, elev)
        res = initialise(prior, scan, cfg, acc_body=np.array([0, 0, 9.81]))
        if height < 2.0:
            assert res.height_source == "scan ground", res
            assert abs(res.heights[0] - height) < 0.05
        assert np.linalg.norm(res.T[:3, 3] - T[:3, 3]) < 0.05, (s, res)
        dyaw = np.arctan2(res.T[1, 0], res.T[0, 0]) - yaw
        assert abs(np.angle(np.exp(1j * dyaw))) < 0.01


@pytest.mark.slow
def test_given_initial_pose_refined_and_bad_one_rejected(seq, tmp_path):
    gt0 = read_tum(seq / "gt_scans.tum").matrices()[0]
    x, y, z = gt0[:3, 3] + [0.3, -0.2, 0.1]
    yaw = np.arctan2(gt0[1, 0], gt0[0, 0]) + 0.05
    T0 = parse_initial_pose(f"{x} {y} {z} 0 0 {yaw}")
    cfg = _cfg(seq, input={"stop": 1.0})
    r = run(seq / "sequence.bag", seq / "map.pcd", tmp_path / "given", cfg, initial_pose=T0)
    assert r.run_info["initialisation"]["method"] == "given"
    assert np.linalg.norm(r.poses[0][:3, 3] - gt0[:3, 3]) < 0.03
    far = T0.copy()
    far[:3, 3] += [40.0, 40.0, 0.0]
    with pytest.raises(InitialisationError, match="given pose does not fit"):
        run(seq / "sequence.bag", seq / "map.pcd", tmp_path / "far", cfg, initial_pose=far)
    info = json.loads((tmp_path / "far" / "run.json").read_text())
    assert info["status"] == "failed" and not (tmp_path / "far" / "trajectory.tum").exists()


def test_initial_pose_parsing(tmp_path):
    T = parse_initial_pose("1 2 3 0 0 1.5707963")
    assert np.allclose(T[:3, 3], [1, 2, 3]) and np.allclose(T[:3, 0], [0, 1, 0], atol=1e-6)
    with pytest.raises(ConfigError, match="6 numbers"):
        parse_initial_pose("1 2 3")
    bad = tmp_path / "bad.txt"
    bad.write_text("1 2 3\n4 5 6\n")
    with pytest.raises(InputFileError, match="4x4"):
        parse_initial_pose(path=str(bad))


@pytest.mark.slow
def test_wrong_topic_is_a_clear_error(seq, tmp_path):
    cfg = _cfg(seq, input={"lidar_topic": "/nope"})
    with pytest.raises(ConfigError, match="/nope"):
        run(seq / "sequence.bag", seq / "map.pcd", tmp_path / "o", cfg)


@pytest.mark.slow
def test_required_imu_missing(seq, tmp_path):
    cfg = _cfg(seq, input={"imu_topic": "/nope", "require_imu": True})
    with pytest.raises(PalocError):
        run(seq / "sequence.bag", seq / "map.pcd", tmp_path / "o", cfg)


@pytest.mark.slow
def test_map_that_does_not_overlap(seq, tmp_path):
    import open3d as o3d

    pts = load_map(seq / "map.pcd").points + np.array([500.0, 0.0, 0.0])
    pts = pts[pts[:, 0] > 505.0]  # only a far part of the room, moved away
    far = tmp_path / "far.pcd"
    o3d.io.write_point_cloud(str(far), o3d.geometry.PointCloud(o3d.utility.Vector3dVector(pts)))
    cfg = _cfg(seq, input={"stop": 1.0})
    with pytest.raises(InitialisationError, match="no hypothesis fits"):
        run(seq / "sequence.bag", far, tmp_path / "o", cfg)


@pytest.mark.slow
def test_cancel_leaves_no_trajectory(seq, tmp_path):
    calls = {"n": 0}

    def cancel() -> bool:
        calls["n"] += 1
        return calls["n"] > 3

    with pytest.raises(RunCancelledError):
        run(seq / "sequence.bag", seq / "map.pcd", tmp_path / "c", _cfg(seq), cancel=cancel)
    info = json.loads((tmp_path / "c" / "run.json").read_text())
    assert info["status"] == "cancelled"
    assert not (tmp_path / "c" / "trajectory.tum").exists()
    assert not list((tmp_path / "c").glob("*.partial*"))


@pytest.mark.slow
def test_sparse_scan_is_skipped_with_warning(seq, tmp_path):
    """A bag where one sweep has only 50 points: that frame is skipped, the run finishes."""
    from paloc.io.bag_reader import SequenceReader
    from paloc.io.bag_writer import BagWriter

    dtype = np.dtype([("x", "f4"), ("y", "f4"), ("z", "f4"), ("time", "f4")])
    bag = tmp_path / "sparse.bag"
    reader = SequenceReader(seq / "sequence.bag")
    with BagWriter(bag) as w:
        for i, scan in enumerate(reader.scans(stop=reader.info().start + 1.0)):
            n = 50 if i == 4 else len(scan)
            cloud = np.zeros(n, dtype)
            cloud["x"], cloud["y"], cloud["z"] = scan.points[:n].T
            cloud["time"] = scan.times[:n]
            w.write_pointcloud2("/points", int(round(scan.stamp * 1e9)), "lidar", cloud)
        imu = reader.imu()
        keep = imu.t < reader.info().start + 1.2
        w.write_imu_batch("/imu", np.round(imu.t[keep] * 1e9), "imu", imu.acc[keep], imu.gyr[keep])
    reader.close()
    (tmp_path / "metadata.json").write_text((seq / "metadata.json").read_text())
    r = run(bag, seq / "map.pcd", tmp_path / "o", _cfg(seq))
    assert any("50 valid points" in w for w in r.warnings)
    assert r.run_info["map_factor"]["scan_skipped"] == 1
    assert r.frames == 9


@pytest.mark.slow
def test_external_odometry_from_the_bag(seq, tmp_path):
    """Recorded odometry (GT with a 3 cm/s drift) + body-frame clouds: the map removes the drift."""
    from scipy.spatial.transform import Rotation

    from paloc.io.bag_reader import SequenceReader
    from paloc.io.bag_writer import BagWriter

    gt = read_tum(seq / "gt_scans.tum")
    T_il = np.asarray(json.loads((seq / "metadata.json").read_text())["T_imu_lidar"])
    dtype = np.dtype([("x", "f4"), ("y", "f4"), ("z", "f4")])
    bag = tmp_path / "ext.bag"
    reader = SequenceReader(seq / "sequence.bag")
    with BagWriter(bag) as w:
        for i, scan in enumerate(reader.scans(stop=reader.info().start + 2.0)):
            ns = int(round(scan.stamp * 1e9))
            body = scan.points @ T_il[:3, :3].T + T_il[:3, 3]
            cloud = np.zeros(len(body), dtype)
            cloud["x"], cloud["y"], cloud["z"] = body.T
            w.write_pointcloud2("/cloud_registered_body", ns, "body", cloud)
            p = gt.positions[i] + np.array([0.003 * i, 0.0, 0.0])
            q = gt.quaternions[i]
            msg = w.build(
                "nav_msgs/msg/Odometry",
                {
                    "header": w.header(ns, "odom", "/odom"),
                    "pose": {
                        "pose": {
                            "position": {"x": p[0], "y": p[1], "z": p[2]},
                            "orientation": {"x": q[0], "y": q[1], "z": q[2], "w": q[3]},
                        }
                    },
                },
            )
            w.write("/odom", "nav_msgs/msg/Odometry", ns, msg)
    reader.close()
    cfg = load_config(
        None,
        "vlp16",
        {
            "odometry": {
                "source": "external",
                "odom_topic": "/odom",
                "cloud_topic": "/cloud_registered_body",
            },
            "input": {"T_imu_lidar": np.eye(4).tolist()},
        },
    )
    r = run(bag, seq / "map.pcd", tmp_path / "o", cfg)
    est = read_tum(tmp_path / "o" / "trajectory.tum")
    n = len(est)
    assert n == 20
    err = np.linalg.norm(est.positions - gt.positions[:n], axis=1)
    assert err.max() < 0.03, err  # the odometry alone is 5.7 cm off at the end
    assert Rotation.from_quat(est.quaternions).as_matrix().shape == (n, 3, 3)
    assert r.run_info["input"]["imu_topic"] is None


@pytest.fixture(scope="module")
def passage_start(tmp_path_factory):
    """20 s that start motionless 14 m inside the featureless passage and walk out of it."""
    from paloc.sim.simulate import SimConfig, simulate_sequence

    out = tmp_path_factory.mktemp("sim") / "corridor"
    cfg = SimConfig(scene="corridor", platform="handheld", lidar="vlp16", seconds=20, seed=2,
                    path_start=35.0, speed=1.3, map_resolution=0.05)  # fmt: skip
    simulate_sequence(cfg, out)
    return out


@pytest.mark.slow
def test_start_inside_the_passage_is_placed_by_a_later_scan(passage_start, tmp_path):
    """The first scan fits anywhere along the passage; the run is tracked from a candidate,
    placed where the scans first see the passage's end, and frame 0 moved by the same shift."""
    seq = passage_start
    r = run(seq / "sequence.bag", seq / "map.pcd", tmp_path / "run", _cfg(seq))
    init = r.run_info["initialisation"]
    assert init["method"] == "deferred"
    assert init["deferred"]["frame"] >= 30 and "ambiguous" in init["deferred"]["first_scan"]
    gt = read_tum(seq / "gt_scans.tum")
    est = read_tum(tmp_path / "run" / "trajectory.tum")
    assert len(est.timestamps) == len(gt.timestamps)
    err = np.linalg.norm(est.positions - gt.positions, axis=1)
    assert np.sqrt(np.mean(err**2)) < 0.03 and err[0] < 0.03


@pytest.mark.slow
def test_passage_start_refused_when_no_scan_places_it(passage_start, tmp_path):
    seq = passage_start
    short = _cfg(seq, input={"stop": 8.0})  # ends before the scans can see the passage's end
    with pytest.raises(DegenerateStartError, match="no later scan could fix it"):
        run(seq / "sequence.bag", seq / "map.pcd", tmp_path / "short", short)
    info = json.loads((tmp_path / "short" / "run.json").read_text())
    assert info["status"] == "failed" and not (tmp_path / "short" / "trajectory.tum").exists()
    off = _cfg(seq, init={"deferred": False})
    with pytest.raises(DegenerateStartError, match="give --initial-pose$"):
        run(seq / "sequence.bag", seq / "map.pcd", tmp_path / "off", off)
