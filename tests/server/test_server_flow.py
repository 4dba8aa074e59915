"""The whole service flow over HTTP with the real engine on a small simulated sequence:
upload bag and map -> run -> progress -> trajectory and outputs -> evaluation of a "SLAM"
trajectory against the run -> leaderboard and comparison. On SQLite it is driven by the CI
client commands (``paloc submit --wait``, ``paloc score --max-ate``), on PostgreSQL+Redis by
the Python client; both use real uvicorn and worker processes."""

from __future__ import annotations

import subprocess
from pathlib import Path

import numpy as np
import pytest

from helpers.service import PALOC, REPO, initial_pose, noisy_copy, start_service, stop_service
from paloc_server.client import Client, sidecar_overrides

pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def sequence(tmp_path_factory: pytest.TempPathFactory) -> Path:
    from paloc.sim.simulate import SimConfig, simulate_sequence

    out = tmp_path_factory.mktemp("sim") / "corridor"
    simulate_sequence(
        SimConfig(scene="corridor", platform="handheld", lidar="vlp16", seconds=8, seed=1), out
    )
    return out


def check_outputs(client: Client, run: dict, out: Path) -> Path:
    kinds = {a["kind"] for a in run["artifacts"]}
    assert {
        "trajectory_tum",
        "trajectory_kitti",
        "report",
        "diagnostics",
        "assembled_map",
    } <= kinds, kinds
    assert all(a["attempt"] == 1 for a in run["artifacts"])
    trajectory = client.download(run["id"], "trajectory_tum", out / "trajectory.tum")
    poses = np.loadtxt(trajectory)
    assert poses.shape[1] == 8 and len(poses) >= 30
    assert len(poses) <= run["progress"]["frames_done"] <= run["progress"]["frames_total"]
    return trajectory


def check_export(client: Client, run_id: int, sequence: Path, tmp_path: Path) -> None:
    """The run's ground truth at 50 Hz as CSV with sigmas and flags, KITTI as a zip, another
    frame; bad requests are a 422 naming the field."""
    import io
    import zipfile

    from paloc.io.trajectory_io import read_tum

    url = f"/api/v1/runs/{run_id}/trajectory"
    csv_answer = client.http.get(url, params={"rate": 50, "format": "csv"})
    assert csv_answer.status_code == 200, csv_answer.text
    lines = csv_answer.text.splitlines()
    assert lines[0].startswith("# paloc ground truth from") and "certified" in lines[0]
    rows = [r.split(",") for r in lines if not r.startswith("#")][1:]
    frames = np.loadtxt(client.download(run_id, "trajectory_tum", tmp_path / "frames.tum"))
    assert len(rows) == int((frames[-1, 0] - frames[0, 0]) * 50 + 1e-6) + 1
    assert {r[14] for r in rows} <= {"certified", "bridged", "lost"} and {r[15] for r in rows} == {
        "imu"
    }
    truth = read_tum(sequence / "gt_imu.tum")
    poses = np.array([[float(v) for v in r[:4]] for r in rows])
    err = np.linalg.norm(poses[:, 1:4] - truth.interpolate(poses[:, 0]).positions, axis=1)
    assert np.median(err) < 0.03, np.median(err)
    kitti = client.http.get(url, params={"rate": 10, "format": "kitti", "frame": "lidar"})
    assert kitti.status_code == 200 and kitti.headers["content-type"] == "application/zip"
    names = zipfile.ZipFile(io.BytesIO(kitti.content)).namelist()
    assert sorted(names) == [
        f"run{run_id}_ground_truth_lidar.kitti",
        f"run{run_id}_ground_truth_lidar.times.txt",
    ]
    for params, field in (
        ({"rate": 50, "extrinsic": "1 2 3"}, "extrinsic"),
        ({"at": "1.0,2.0"}, "stamps"),
        ({"rate": 50, "frame": "camera_left"}, "frame"),
    ):
        bad = client.http.get(url, params=params)
        assert bad.status_code == 422 and bad.json()["detail"].startswith(f"{field}: "), bad.text
    assert client.http.get(url, params={"rate": 0}).status_code == 422
    page = client.http.get(f"/api/v1/runs/{run_id}/certificate")
    assert page.status_code == 200 and page.headers["content-type"].startswith("text/html")
    assert "sequence.bag" in page.text and "map.pcd" in page.text  # as uploaded


def test_flow_sqlite_with_cli_clients(sequence: Path, tmp_path: Path) -> None:
    service, token = start_service(tmp_path / "svc", "sqlite")
    try:
        service.start_worker()
        bag, pmap = sequence / "sequence.bag", sequence / "map.pcd"
        out = tmp_path / "results"
        pose_file = tmp_path / "T0.txt"  # the corridor is symmetric: say which end we start at
        np.savetxt(pose_file, np.reshape(initial_pose(sequence), (4, 4)))
        submit = subprocess.run(
            [
                *PALOC,
                "submit",
                str(bag),
                "--map",
                str(pmap),
                "--server",
                service.url,
                "--token",
                token,
                "--preset",
                "vlp16",
                "--wait",
                "--out",
                str(out),
                "--timeout",
                "600",
                "--set",
                "input.stop=4.5",
                "--initial-pose-file",
                str(pose_file),
            ],
            capture_output=True,
            text=True,
            timeout=900,
            cwd=REPO,
        )
        assert submit.returncode == 0, submit.stderr[-3000:]
        assert "frames" in submit.stderr  # progress was shown
        run_id = int(submit.stdout.split("run ")[1].split()[0])
        client = Client(service.url, token)
        run = client.run(run_id)
        assert run["state"] == "succeeded"
        check_outputs(client, run, tmp_path)
        assert (out / "trajectory.tum").read_bytes() == (tmp_path / "trajectory.tum").read_bytes()
        check_export(client, run_id, sequence, tmp_path)
        for path in (f"/api/v1/runs/{run_id}/certificate", f"/api/v1/runs/{run_id}/trajectory"):
            assert str(service.root) not in client.http.get(path).text  # no server path
        estimate = noisy_copy(sequence / "gt_scans.tum", tmp_path / "slam.tum", 0.02)

        def score(limit: float) -> subprocess.CompletedProcess:
            return subprocess.run(
                [
                    *PALOC,
                    "score",
                    str(estimate),
                    "--run",
                    str(run_id),
                    "--server",
                    service.url,
                    "--token",
                    token,
                    "--max-ate",
                    str(limit),
                    "--label",
                    "noisy-slam",
                ],
                capture_output=True,
                text=True,
                timeout=300,
                cwd=REPO,
            )

        good = score(0.5)
        assert good.returncode == 0, good.stderr
        assert "ATE RMSE" in good.stdout
        bad = score(0.001)
        assert bad.returncode == 1 and "above the limit" in bad.stderr
        board = client.get(f"/sequences/{run['sequence_id']}/leaderboard")
        assert [e["label"] for e in board] == ["noisy-slam"]
        assert 0.01 < board[0]["ate_rmse"] < 0.5
        # a trajectory plus a map: the run's own assembled map scored against the prior map
        assembled = client.download(run_id, "assembled_map", tmp_path / "slam_map.pcd")
        with_map = client.evaluate(run_id, estimate, "noisy-slam+map", {}, assembled)
        accuracy = with_map["report"]["map_evaluation"]["map"]
        assert accuracy["points"]["estimate"] > 1000
        assert accuracy["fitness"] > 0.5
        assert accuracy["mean_est_to_ref_m"] < 0.2  # accurate, though it covers part of the map
        assert accuracy["mean_ref_to_est_m"] > accuracy["mean_est_to_ref_m"]
        # an unreadable trajectory is named as the user sent it, not by the server's copy
        garbage = client.http.post(
            f"/api/v1/runs/{run_id}/evaluations",
            files={"trajectory": ("garbage.tum", b"not a pose\n")},
        )
        assert garbage.status_code == 422 and "garbage.tum" in garbage.json()["detail"]
        assert str(service.root) not in garbage.text and "/tmp" not in garbage.text
        tiny_voxel = client.http.post(  # was a 500 from the voxel filter
            f"/api/v1/runs/{run_id}/evaluations",
            data={"params": '{"map_voxel": 1e-9}'},
            files={
                "trajectory": ("slam.tum", estimate.read_bytes()),
                "map": ("slam_map.pcd", assembled.read_bytes()),
            },
        )
        assert tiny_voxel.status_code == 422, tiny_voxel.text
    finally:
        stop_service(service)


@pytest.mark.postgres
@pytest.mark.redis
def test_flow_postgres_redis(sequence: Path, tmp_path: Path) -> None:
    service, token = start_service(tmp_path / "svc", "postgres")
    try:
        service.start_worker()
        client = Client(service.url, token)
        bag = sequence / "sequence.bag"
        seq = client.upload(bag, "sequence")
        pmap = client.upload(sequence / "map.pcd", "map")
        assert client.get(f"/sequences/{seq['resource_id']}")["info"]["scan_count"] >= 40
        overrides = {
            **sidecar_overrides(bag),
            "input": {**sidecar_overrides(bag)["input"], "stop": 4.5},
        }
        run = client.create_run(
            seq["resource_id"], pmap["resource_id"], "vlp16", overrides, initial_pose(sequence)
        )
        seen: list[dict] = []
        run = client.wait(run["id"], seen.append, poll_s=1.0, timeout_s=600)
        assert run["state"] == "succeeded", run
        assert any(u["progress"].get("frames_total") for u in seen)
        trajectory = check_outputs(client, run, tmp_path)
        evaluations = [
            client.evaluate(
                run["id"],
                noisy_copy(sequence / "gt_scans.tum", tmp_path / f"e{s}.tum", s),
                label=f"sigma {s}",
            )
            for s in (0.01, 0.05)
        ]
        ates = [e["ate_rmse"] for e in evaluations]
        assert ates[0] < ates[1]
        assert evaluations[0]["report"]["trajectory"]["alignment"]
        board = client.get(f"/sequences/{seq['resource_id']}/leaderboard")
        assert [e["label"] for e in board] == ["sigma 0.01", "sigma 0.05"]
        again = client.post(f"/evaluations/{evaluations[0]['id']}/rescore")
        assert again["ate_rmse"] == pytest.approx(ates[0])
        assert again["report"]["evaluator_version"] == evaluations[0]["report"]["evaluator_version"]
        # the run's own trajectory scores (near) zero against itself
        self_score = client.evaluate(run["id"], trajectory, "self", {"align": "none"})
        assert self_score["ate_rmse"] < 1e-6
    finally:
        stop_service(service)
