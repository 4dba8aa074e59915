"""Loss detection, recovery, solver failures (and a long bridge the solver must carry) and
determinism, end to end on a short simulated VLP-16 sequence in the motion-capture-like hall."""

from __future__ import annotations

import contextlib
import csv
import json
import os
import re
import shutil

import gtsam
import numpy as np
import pytest

from helpers.engine import BURST, FailingSmoother, FlakySmoother, burst_bag, frames_fail, link_fails
from paloc.engine.config_loader import load_config
from paloc.engine.pipeline import run
from paloc.io.bag_reader import SequenceReader
from paloc.io.bag_writer import BagWriter
from paloc.io.trajectory_io import read_tum

pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def seq(tmp_path_factory):
    from paloc.sim.simulate import SimConfig, simulate_sequence

    out = tmp_path_factory.mktemp("sim") / "mcr"
    cfg = SimConfig(
        scene="mcr", platform="handheld", lidar="vlp16", seconds=12, seed=3, map_resolution=0.05
    )
    simulate_sequence(cfg, out)
    return out


def _cfg(seq, **over):
    meta = json.loads((seq / "metadata.json").read_text())["noise"]["imu"]
    imu = {"acc_noise": meta["acc_noise_density"], "gyr_noise": meta["gyro_noise_density"]}
    return load_config(None, "vlp16", {"imu": imu, **over})


def _rows(out) -> list[dict]:
    with open(out / "diagnostics.csv") as fh:
        return [r for r in csv.DictReader(fh) if int(r["frame"]) >= 0]


def _errors(seq, out) -> np.ndarray:
    """Position error of every pose against the exact ground truth at its stamp."""
    gt = read_tum(seq / "gt_scans.tum")
    est = read_tum(out / "trajectory.tum")
    i = np.searchsorted(gt.timestamps, est.timestamps - 1e-6)
    assert np.allclose(est.timestamps, gt.timestamps[i])
    return np.linalg.norm(est.positions - gt.positions[i], axis=1)


@contextlib.contextmanager
def _map_cache(path):
    """``PALOC_MAP_CACHE`` set to ``path`` for the block (a cache no other test has filled)."""
    before = os.environ.get("PALOC_MAP_CACHE")
    os.environ["PALOC_MAP_CACHE"] = str(path)
    try:
        yield
    finally:
        if before is None:
            del os.environ["PALOC_MAP_CACHE"]
        else:
            os.environ["PALOC_MAP_CACHE"] = before


@pytest.fixture(scope="module")
def normal(seq):
    out = seq / "normal"
    with _map_cache(seq / "map-cache"):
        r = run(seq / "sequence.bag", seq / "map.pcd", out, _cfg(seq))
    return out, r


def test_the_same_input_twice_gives_the_same_trajectory(seq, normal, tmp_path):
    """The second run takes the map's structure from the cache the first one filled."""
    out, first = normal
    again = tmp_path / "again"
    with _map_cache(seq / "map-cache"):
        second = run(seq / "sequence.bag", seq / "map.pcd", again, _cfg(seq))
    assert (first.run_info["map_cache"]["hit"], second.run_info["map_cache"]["hit"]) == (
        False,
        True,
    )
    for name in ("trajectory.tum", "covariance.npy", "odometry.tum"):
        assert (again / name).read_bytes() == (out / name).read_bytes(), name


def test_a_normal_run_is_certified_throughout(seq, normal):
    out, r = normal
    q = r.run_info["quality"]
    assert q["verdict"] == "pass" and q["certified_coverage"] == 1.0
    assert {row["status"] for row in _rows(out)} == {"certified"}
    assert _errors(seq, out).max() < 0.03


def _cli(*args: str) -> tuple[int, str]:
    """``paloc`` in-process through its real entry point: exit code and stderr."""
    import contextlib
    import io
    import sys

    from paloc.cli import main

    err, argv = io.StringIO(), sys.argv
    sys.argv = ["paloc", *args]
    try:
        with contextlib.redirect_stderr(err), contextlib.redirect_stdout(io.StringIO()):
            main()
        code = 0
    except SystemExit as exc:
        code = int(exc.code or 0)
    finally:
        sys.argv = argv
    return code, err.getvalue()


def test_a_scan_burst_from_a_displaced_pose_is_detected_bridged_and_recovered(seq, tmp_path):
    """Through the CLI: the run is written, says DEGRADED and exits 3."""
    import yaml

    bag = burst_bag(seq, tmp_path / "burst", BURST)
    out = tmp_path / "out"
    config = tmp_path / "engine.yaml"
    config.write_text(yaml.safe_dump(_cfg(seq).model_dump(mode="json", exclude={"preset"})))
    code, err = _cli("run", str(bag), "--map", str(seq / "map.pcd"), "--out", str(out),
                     "--config", str(config), "--preset", "vlp16")  # fmt: skip
    assert code == 3, err
    assert "quality DEGRADED: 91.7 % of frames certified" in err
    info = json.loads((out / "run.json").read_text())
    rows = _rows(out)
    a, b = BURST
    for row in rows[a:b]:  # every burst frame: its registration rejected, the pose bridged
        assert row["trust"] == "0" and row["status"] == "bridged", row
        # registered from the prediction, a displaced scan either fits the map badly there
        # or is pulled to where it fits, away from the prediction
        assert re.search(r"from the prediction|fitness [.0-9]+ < ", row["trust_reason"]), row
    # the front end's jump into the burst disagrees with the IMU; its step back out depends on
    # how much of its local map the displaced scans took over (rejected, or within the gate):
    # what matters is that the bridge holds, asserted below
    assert rows[a]["odometry_rejected"] == "1"
    assert all(row["status"] == "certified" for row in rows[b:])  # recovered at once
    err = _errors(seq, out)
    certified = np.array([row["status"] == "certified" for row in rows])
    assert err[certified].max() < 0.03
    assert err.max() < 0.05  # the IMU bridged the burst without being pulled away
    q = info["quality"]
    assert q["verdict"] == "degraded", q
    assert q["certified_coverage"] == pytest.approx((len(rows) - (b - a)) / len(rows), abs=1e-5)
    assert q["segments"][0]["status"] == "bridged" and q["segments"][0]["frames"] == [a, b - 1]
    assert any("coverage" in w for w in info["warnings"])


def _gap_bag(seq, dst, t0: float, t1: float):
    """The bag without any message (scans and IMU) between t0 and t1 s after its start."""
    dtype = np.dtype([("x", "f4"), ("y", "f4"), ("z", "f4"), ("time", "f4")])
    dst.mkdir(parents=True, exist_ok=True)
    with SequenceReader(seq / "sequence.bag") as reader, BagWriter(dst / "sequence.bag") as w:
        start = reader.info().start
        imu = reader.imu()
        keep = (imu.t < start + t0) | (imu.t >= start + t1)
        w.write_imu_batch("/imu", np.round(imu.t[keep] * 1e9), "imu", imu.acc[keep], imu.gyr[keep])
        for scan in reader.scans():
            if start + t0 <= scan.stamp < start + t1:
                continue
            cloud = np.zeros(len(scan), dtype)
            cloud["x"], cloud["y"], cloud["z"] = np.asarray(scan.points, float).T
            cloud["time"] = scan.times
            w.write_pointcloud2("/points", int(round(scan.stamp * 1e9)), "lidar", cloud)
    shutil.copy(seq / "metadata.json", dst / "metadata.json")
    return dst / "sequence.bag"


def test_a_short_hole_in_the_recording_is_bridged_by_the_front_end(seq, tmp_path):
    """1.5 s without scans or IMU (dropped messages): the IMU is not integrated over the hole,
    the front end's 2 m step carries the run across, and every frame stays certified."""
    bag = _gap_bag(seq, tmp_path / "gap", 4.0, 5.5)
    r = run(bag, seq / "map.pcd", tmp_path / "out", _cfg(seq))
    assert r.run_info["quality"]["verdict"] == "pass"
    assert r.frames == 105 and not r.run_info["events"]
    assert _errors(seq, tmp_path / "out").max() < 0.03


def test_a_long_hole_is_found_again_by_a_search_and_tracked_as_a_new_segment(seq, tmp_path):
    """4 s without any message: nothing can bridge 5 m of walking; the first frame after the
    hole does not fit where the bridge puts it, a search around it (radius grown with the
    time lost) finds the run, that frame is flagged lost and a new segment is certified."""
    bag = _gap_bag(seq, tmp_path / "gap", 3.5, 7.5)
    out = tmp_path / "out"
    r = run(bag, seq / "map.pcd", out, _cfg(seq))
    events = r.run_info["events"]
    assert [e["event"] for e in events] == ["relocalised (local)"] and events[0]["moved_m"] > 1
    rows = _rows(out)
    k = events[0]["frame"]
    assert rows[k]["status"] == "lost" and "search found the run" in rows[k]["status_reason"]
    assert [row["status"] for row in rows[k + 1 :]] == ["certified"] * (len(rows) - k - 1)
    err = _errors(seq, out)
    certified = np.array([row["status"] == "certified" for row in rows])
    assert certified.sum() == len(rows) - 1 and err[certified].max() < 0.03
    assert r.run_info["factors"]["segment"] >= 1


def _flaky(monkeypatch, fail_from: int, times: int):
    monkeypatch.setattr(FlakySmoother, "calls", 0)
    monkeypatch.setattr(FlakySmoother, "fail_from", fail_from)
    monkeypatch.setattr(FlakySmoother, "times", times)
    monkeypatch.setattr(gtsam, "IncrementalFixedLagSmoother", FlakySmoother)


def test_an_indeterminate_system_is_stabilised_and_the_run_goes_on(seq, monkeypatch, tmp_path):
    _flaky(monkeypatch, fail_from=50, times=1)
    r = run(seq / "sequence.bag", seq / "map.pcd", tmp_path / "o", _cfg(seq))
    assert r.run_info["status"] == "finished"
    assert r.run_info["factors"]["solver_restart"] >= 1
    assert r.run_info["factors"]["stabilising_prior"] >= 1
    assert r.run_info["solver_recoveries"] == 0 and not r.run_info["events"]
    assert _errors(seq, tmp_path / "o").max() < 0.03


def _failing(monkeypatch, fails) -> type[FailingSmoother]:
    monkeypatch.setattr(FailingSmoother, "fails", staticmethod(fails))
    monkeypatch.setattr(FailingSmoother, "failures", 0)
    monkeypatch.setattr(gtsam, "IncrementalFixedLagSmoother", FailingSmoother)
    return FailingSmoother


def _solver_run(seq, out, **over):
    """A run whose solver fails somewhere: it finishes, every scan has a pose, and the
    failure is an event, a counter and a warning."""
    r = run(seq / "sequence.bag", seq / "map.pcd", out, _cfg(seq, **over))
    info = json.loads((out / "run.json").read_text())
    assert info["status"] == "finished" and "error" not in info
    assert r.frames == 120 and len(read_tum(out / "trajectory.tum").timestamps) == 120
    events = [e for e in info["events"] if e["event"] == "solver failure: new graph segment"]
    assert info["solver_recoveries"] >= len(events) >= 1
    assert sum("the solver failed numerically" in w for w in info["warnings"]) == len(events)
    return info, events, np.array([row["status"] for row in _rows(out)]), _rows(out)


def _near_failure(rows, frames) -> None:
    """The frames within 1 s (graph.recovery_flag_seconds) of a failure are not certified,
    and say why."""
    for k in frames:
        assert rows[k]["status"] == "bridged", rows[k]
        assert "the solver failed at frame" in rows[k]["status_reason"], rows[k]
        assert "linear system detected" in rows[k]["status_reason"], rows[k]
        assert "a new graph segment starts there" in rows[k]["status_reason"], rows[k]


def test_a_failure_no_restart_fixes_starts_a_new_segment_and_the_run_goes_on(
    seq, monkeypatch, tmp_path
):
    """Every solve that holds the link into frame 60 fails (the frame's update and each
    stabilised restart): the graph starts a new segment at frame 60 from the last good state,
    the frames around it are bridged and say why, and the new segment is certified again."""
    failing = _failing(monkeypatch, link_fails(60))
    out = tmp_path / "o"
    info, events, status, rows = _solver_run(seq, out)
    assert failing.failures == 4  # the update and its three restarts
    assert info["factors"]["solver_restart"] == 3 and info["solver_recoveries"] == 1
    assert [(e["frames"], e["solved"]) for e in events] == [([60, 60], True)]
    assert "near variable v60" in events[0]["error"]
    _near_failure(rows, range(51, 71))
    assert np.all(status[:49] == "certified") and np.all(status[75:] == "certified")
    assert info["timing"]["smoothing"]["segments"] == 2
    assert "fallback" not in info["timing"]["smoothing"]
    assert np.isfinite(np.load(out / "covariance.npy")).all()
    err = _errors(seq, out)
    assert err[status == "certified"].max() < 0.03 and err.max() < 0.10


def test_numerical_failures_over_several_frames_are_bridged_and_the_run_goes_on(
    seq, monkeypatch, tmp_path
):
    """Every solve that holds a state of frames 60-62 fails, however it is tried: those
    frames keep the poses they were predicted at, the next frame starts a new segment, and
    the run is certified again a second later."""
    _failing(monkeypatch, frames_fail(range(60, 63)))
    out = tmp_path / "o"
    info, events, status, rows = _solver_run(seq, out)
    assert [e["frames"][0] for e in events] == [60] and events[0]["frames"][1] >= 62
    assert events[0]["solved"] and info["solver_recoveries"] >= 3  # solved once past them
    _near_failure(rows, range(51, 73))
    assert np.all(status[:49] == "certified") and np.all(status[80:] == "certified")
    err = _errors(seq, out)
    assert err[status == "certified"].max() < 0.03 and err.max() < 0.10


def test_a_solver_that_keeps_failing_still_gives_every_frame_a_pose(seq, monkeypatch, tmp_path):
    """The solver fails on every update from the 50th on: each frame starts a segment of its own
    that cannot be solved and keeps the pose it was predicted at (odometry and IMU from the
    last good state); nothing from there on is certified, and the verdict is fail."""
    from paloc.commands.run import report_quality

    _flaky(monkeypatch, fail_from=50, times=10**9)
    out = tmp_path / "o"
    info, events, status, rows = _solver_run(seq, out)
    assert len(events) == 1 and events[0]["frames"] == [49, 119] and not events[0]["solved"]
    assert info["solver_recoveries"] == 71
    _near_failure(rows, range(40, 120))
    assert np.all(status[:39] == "certified")
    assert info["quality"]["verdict"] == "fail" and report_quality(info) == 4
    err = _errors(seq, out)
    assert err[status == "certified"].max() < 0.03 and err.max() < 0.3


def test_a_long_bridge_on_odometry_and_imu_alone_stays_solvable(seq, tmp_path):
    """No registration is ever trusted (and no search anchors one): 12 s of odometry and
    IMU alone, 6 s of it walking. The solver never fails, the marginals are computed, and
    every frame is bridged."""
    out = tmp_path / "o"
    over = {"tracking": {"min_fitness": 0.99, "recover": False}, "init": {"deferred": False}}
    r = run(seq / "sequence.bag", seq / "map.pcd", out, _cfg(seq, **over))
    info = r.run_info
    assert info["status"] == "finished" and r.frames == 120
    assert "solver_restart" not in info["factors"] and info["solver_recoveries"] == 0
    assert not any("marginal" in w for w in info["warnings"])
    assert np.isfinite(np.load(out / "covariance.npy")).all()
    assert {row["status"] for row in _rows(out)} == {"bridged"}
    assert _errors(seq, out).max() < 0.05


def test_a_room_cut_out_of_the_map_is_bridged_and_re_acquired(tmp_path):
    """A procedural world whose TLS survey missed a room: inside it no registration is
    trusted and the odometry and IMU bridge the pose (flagged, never certified); walking out
    of it, the map registration is re-acquired and certified again."""
    from paloc.io.map_loader import load_map
    from paloc.io.point_clouds import write_pcd
    from paloc.sim.simulate import SimConfig, simulate_sequence

    seq = tmp_path / "world"
    cfg = SimConfig(world="procedural", seed=2012, seconds=50.0, lidar="vlp16", rooms=3,
                    platform="handheld", tls_step_deg=0.5, map_resolution=0.05)  # fmt: skip
    sim = simulate_sequence(cfg, seq)
    room = next(r for r in sim.metadata["world"]["rooms"] if r["id"] == 2)
    lo, hi = np.asarray(room["rect"][0]) - 0.35, np.asarray(room["rect"][1]) + 0.35
    pts = load_map(seq / "map.pcd").points
    write_pcd(seq / "map_cut.pcd", pts[~np.all((pts[:, :2] > lo) & (pts[:, :2] < hi), axis=1)])
    out = tmp_path / "out"
    r = run(seq / "sequence.bag", seq / "map_cut.pcd", out, _cfg(seq))
    rows = _rows(out)
    gt = read_tum(seq / "gt_scans.tum").positions[: len(rows)]
    inside = np.all((gt[:, :2] > lo + 1.0) & (gt[:, :2] < hi - 1.0), axis=1)  # well inside
    assert inside.sum() > 100
    status = np.array([row["status"] for row in rows])
    assert not np.any(status[inside] == "certified")
    first_in = np.flatnonzero(inside)[0]
    # (this walk starts in motion: the first scans are deskewed before the velocity is known,
    # their registrations are centimetres off and those frames stay uncertified; the scans
    # see into the missing room through its door some metres before entering it)
    assert np.all(status[3 : first_in - 30] == "certified")
    uncertified = np.flatnonzero(status != "certified")
    assert np.all(status[uncertified[-1] + 1 :] == "certified")  # re-acquired ...
    assert len(status) - uncertified[-1] > 50  # ... well before the end
    assert "re-acquired" in rows[uncertified[-1]]["status_reason"]
    err = _errors(seq, out)
    assert err[status == "certified"].max() < 0.03 and err.max() < 0.10
    assert r.run_info["quality"]["verdict"] == "fail"  # most of the walk is in the missing room
