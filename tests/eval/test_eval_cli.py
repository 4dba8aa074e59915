"""``paloc eval`` and ``paloc eval-map`` end to end through the real CLI entry point."""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import open3d as o3d
from scipy.spatial.transform import Rotation

from paloc.core.trajectory import Trajectory
from paloc.io.trajectory_io import write_tum


def run(*args: str) -> subprocess.CompletedProcess:
    """The real entry point (``paloc.cli.main``) in-process: exit code, stdout, stderr."""
    import contextlib
    import io

    from paloc.cli import main

    out, err = io.StringIO(), io.StringIO()
    code = 0
    argv = sys.argv
    sys.argv = ["paloc", *args]
    try:
        with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
            main()
    except SystemExit as exc:
        code = int(exc.code or 0)
    finally:
        sys.argv = argv
    return subprocess.CompletedProcess(args, code, out.getvalue(), err.getvalue())


def write_pair(tmp_path) -> tuple[str, str]:
    t = np.arange(200) * 0.1
    a = 0.2 * t
    pos = np.column_stack([5 * np.cos(a), 5 * np.sin(a), 0.1 * t])
    rot = Rotation.from_euler("z", a[:, None])
    ref = Trajectory.from_rotations(t, pos, rot)
    est = Trajectory.from_rotations(t[::2] + 0.002, pos[::2] + [0.1, 0.0, 0.0], rot[::2])
    write_tum(tmp_path / "ref.txt", ref)
    write_tum(tmp_path / "est.txt", est)
    return str(tmp_path / "ref.txt"), str(tmp_path / "est.txt")


def test_eval_json_and_outputs(tmp_path) -> None:
    ref, est = write_pair(tmp_path)
    diag = tmp_path / "diag.csv"
    diag.write_text("t,D_e,map_factor\n0.0,0.1,full\n1.0,0.5,partial\n2.0,0.9,skipped\n")
    out = tmp_path / "out"
    res = run(
        "eval",
        ref,
        est,
        "--json",
        "--out",
        str(out),
        "--rpe-delta",
        "1,5",
        "--diagnostics",
        str(diag),
    )
    assert res.returncode == 0, res.stderr
    report = json.loads(res.stdout)
    assert report["schema_version"] and report["evaluator_version"]
    tr = report["trajectory"]
    assert tr["association"]["matched"] == 100
    assert tr["alignment"]["method"] == "none" and tr["alignment"]["n_poses_used"] == 0
    assert abs(tr["ape"]["translation"]["rmse"] - 0.1) < 1e-9
    assert [r["delta"] for r in tr["rpe"]["translation"]] == [1.0, 5.0]
    assert json.loads((out / "report.json").read_text())["trajectory"] == tr
    for name in ("trajectory_top", "ape_over_time", "rpe_boxes", "degeneracy"):
        for ext in ("png", "svg"):
            assert (out / "plots" / f"{name}.{ext}").stat().st_size > 1000
    errors = np.loadtxt(out / "errors.csv", delimiter=",", skiprows=1)
    assert errors.shape == (100, 3)


def test_eval_errors_are_one_line(tmp_path) -> None:
    ref, est = write_pair(tmp_path)
    res = run("eval", ref, est, "--t-offset", "100")
    assert res.returncode == 2
    assert res.stderr.strip().count("\n") == 0
    assert "matched 0 of 100 poses with max_diff 0.01 s and offset 100 s" in res.stderr
    (tmp_path / "bad.txt").write_text("0 0 0 0 0 0 0 1\n1 0 0 zero 0 0 0 1\n")
    res = run("eval", ref, str(tmp_path / "bad.txt"))
    assert res.returncode == 2 and "bad.txt: line 2: 'zero' is not a number" in res.stderr
    res = run("eval", ref, est, "--align", "se4")
    assert (
        res.returncode == 2
        and "align: Input should be 'none', 'se3', 'sim3' or 'origin' (got 'se4')" in res.stderr
    )


def test_eval_map_cli(tmp_path) -> None:
    u = np.arange(0, 2, 0.02)
    x, y = np.meshgrid(u, u)
    plane = np.column_stack([x.ravel(), y.ravel(), np.zeros(x.size)])
    for name, pts in (("ref.pcd", plane), ("est.pcd", plane + [0, 0, 0.03])):
        o3d.io.write_point_cloud(
            str(tmp_path / name), o3d.geometry.PointCloud(o3d.utility.Vector3dVector(pts))
        )
    out = tmp_path / "m"
    res = run(
        "eval-map",
        str(tmp_path / "ref.pcd"),
        str(tmp_path / "est.pcd"),
        "--json",
        "--out",
        str(out),
        "--thresholds",
        "0.05,0.01",
    )
    assert res.returncode == 0, res.stderr
    m = json.loads(res.stdout)["map"]
    rows = {r["tau_m"]: r for r in m["thresholds"]}
    assert abs(rows[0.05]["ac_m"] - 0.03) < 1e-6 and rows[0.05]["com"] == 1.0
    assert rows[0.01]["com"] == 0.0
    assert (out / "error_map.ply").exists() and (out / "plots" / "map_error_histogram.svg").exists()
