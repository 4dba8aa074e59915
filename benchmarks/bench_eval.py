"""Speed of ``paloc.eval`` against evo in the same run, with the numbers compared.

1. APE + RPE on a long trajectory (default 100 k poses): association, SE(3) Umeyama, APE
   translation/rotation, RPE translation over 1 frame and over 10 m; paloc and evo 1.38.1 on the
   same data, largest statistic difference reported.
2. The whole command as users run it (``--process``): ``paloc eval REF EST --align se3`` on
   two TUM files of N poses, start-up and file reading included, against ``evo_ape tum REF EST
   -a`` + ``evo_rpe tum REF EST -a`` on the same files; wall and CPU time of each process, with
   Python's bytecode cache warm, as in an installed package.
3. Map ACC/COM: an estimated map of N points against a reference map of N points
   (default 5 M each), all metrics at the MapEval thresholds.

Run: ``.venv/bin/python benchmarks/bench_eval.py [--poses 100000] [--points 5000000]
[--process]``.
"""

from __future__ import annotations

import argparse
import copy
import json
import os
import re
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
from scipy.spatial.transform import Rotation

from paloc.core.trajectory import Trajectory
from paloc.eval.alignment import compute_alignment
from paloc.eval.ape import ape
from paloc.eval.map_metrics import evaluate_maps
from paloc.eval.rpe import rpe
from paloc.eval.sync import associate


def make_trajectories(n: int, seed: int = 0) -> tuple[Trajectory, Trajectory]:
    rng = np.random.default_rng(seed)
    t = 1.7e9 + np.arange(n) * 0.1
    a = 1e-3 * np.arange(n)
    pos = np.column_stack([50 * np.cos(a), 30 * np.sin(2 * a), 0.01 * np.arange(n) * 0.1])
    rot = Rotation.from_euler("zyx", np.column_stack([a, 0.1 * np.sin(7 * a), 0.05 * np.cos(a)]))
    ref = Trajectory.from_rotations(t, pos, rot)
    te = t + rng.uniform(-0.004, 0.004, n)
    pe = pos + rng.normal(0, 0.05, (n, 3)) + np.outer(np.arange(n), [1e-5, -1e-5, 0])
    re = Rotation.from_rotvec(rng.normal(0, 0.005, (n, 3))) * rot
    off = Rotation.from_euler("z", 0.4)
    est = Trajectory.from_rotations(te, pe @ off.as_matrix().T + [3, -2, 1], off * re)
    return ref, est


def paloc_traj(ref: Trajectory, est: Trajectory) -> dict:
    assoc = associate(ref, est, max_diff=0.01)
    al = compute_alignment(assoc.ref, assoc.est, "se3")
    e = al.apply(assoc.est)
    return {
        "ape_trans": ape(assoc.ref, e, "translation").stats,
        "ape_rot": ape(assoc.ref, e, "rotation_angle_deg").stats,
        "rpe_1f": rpe(assoc.ref, e, "translation", 1, "f").stats,
        "rpe_10m": rpe(assoc.ref, e, "translation", 10.0, "m").stats,
    }


def evo_traj(ref: Trajectory, est: Trajectory) -> dict:
    from evo.core import metrics, sync
    from evo.core.trajectory import PoseTrajectory3D
    from evo.main_ape import ape as evo_ape
    from evo.main_rpe import rpe as evo_rpe

    def conv(tr: Trajectory) -> PoseTrajectory3D:
        return PoseTrajectory3D(
            positions_xyz=tr.positions.copy(),
            orientations_quat_wxyz=tr.quaternions_wxyz.copy(),
            timestamps=tr.timestamps.copy(),
        )

    r, e = sync.associate_trajectories(conv(ref), conv(est), max_diff=0.01)
    e.align(r)  # once, as paloc does; the metric calls below then use align=False
    pr, unit = metrics.PoseRelation, metrics.Unit
    out = {
        "ape_trans": evo_ape(copy.deepcopy(r), copy.deepcopy(e), pr.translation_part).stats,
        "ape_rot": evo_ape(copy.deepcopy(r), copy.deepcopy(e), pr.rotation_angle_deg).stats,
        "rpe_1f": evo_rpe(
            copy.deepcopy(r), copy.deepcopy(e), pr.translation_part, delta=1, delta_unit=unit.frames
        ).stats,
        "rpe_10m": evo_rpe(
            copy.deepcopy(r),
            copy.deepcopy(e),
            pr.translation_part,
            delta=10.0,
            delta_unit=unit.meters,
        ).stats,
    }
    return out


def bench_trajectory(n: int) -> None:
    ref, est = make_trajectories(n)
    t0 = time.perf_counter()
    ours = paloc_traj(ref, est)
    t_ours = time.perf_counter() - t0
    t0 = time.perf_counter()
    theirs = evo_traj(ref, est)
    t_evo = time.perf_counter() - t0
    worst = 0.0
    for key, stats in ours.items():
        for name in ("rmse", "mean", "median", "std", "min", "max", "sse"):
            a, b = stats[name], float(theirs[key][name])
            worst = max(worst, abs(a - b) / max(abs(b), 1.0))
    print(
        f"## APE + RPE, {n} poses (association, SE(3) Umeyama, APE trans+rot, RPE 1 frame + 10 m)"
    )
    print(
        f"paloc {t_ours:8.3f} s | evo {t_evo:8.3f} s | speed-up {t_evo / t_ours:6.1f}x | "
        f"largest relative statistic difference {worst:.2e}"
    )
    for key in ours:
        print(
            f"  {key:10s} rmse paloc {ours[key]['rmse']:.12f}  evo "
            f"{float(theirs[key]['rmse']):.12f}  (n={ours[key]['n']})"
        )


def _timed(cmd: list[str], env: dict) -> tuple[float, float, str]:
    """(wall s, CPU s of the child, stdout) of one command."""
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    t0 = time.perf_counter()
    out = subprocess.run(cmd, env=env, capture_output=True, text=True, check=True).stdout
    wall = time.perf_counter() - t0
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    return wall, cpu, out


def _evo_rmse(text: str) -> float:
    return float(re.search(r"rmse\s+([0-9.eE+-]+)", text).group(1))


def bench_process(n: int, repeats: int = 3) -> None:
    """The CLI against evo's CLIs on the same two TUM files, whole processes."""
    from paloc.io.trajectory_io import write_tum

    ref, est = make_trajectories(n)
    bindir = Path(sys.executable).parent
    env = {k: v for k, v in os.environ.items() if k != "PYTHONDONTWRITEBYTECODE"}
    with tempfile.TemporaryDirectory() as tmp:
        ref_path, est_path = Path(tmp) / "ref.tum", Path(tmp) / "est.tum"
        write_tum(ref_path, ref)
        write_tum(est_path, est)
        files = [str(ref_path), str(est_path)]
        paloc = [sys.executable, "-m", "paloc.cli", "eval", *files, "--align", "se3"]
        _timed(paloc, env)  # warm-up: bytecode cache and page cache, as for a user's 2nd run
        wall, cpu, _ = sorted(_timed(paloc, env) for _ in range(repeats))[repeats // 2]
        report = json.loads(_timed([*paloc, "--json"], env)[2])["trajectory"]
        ape_wall, ape_cpu, ape_out = _timed([str(bindir / "evo_ape"), "tum", *files, "-a"], env)
        rpe_wall, rpe_cpu, rpe_out = _timed([str(bindir / "evo_rpe"), "tum", *files, "-a"], env)
    evo_wall, evo_cpu = ape_wall + rpe_wall, ape_cpu + rpe_cpu
    print(f"## Whole process, {n} poses: paloc eval --align se3 vs evo_ape -a + evo_rpe -a")
    print(
        f"paloc {wall:6.2f} s wall {cpu:6.2f} s CPU (median of {repeats}) | evo {evo_wall:6.2f} s "
        f"wall {evo_cpu:6.2f} s CPU (ape {ape_wall:.2f} + rpe {rpe_wall:.2f} s wall) | speed-up "
        f"{evo_wall / wall:5.1f}x wall, {evo_cpu / cpu:5.1f}x CPU"
    )
    print(
        f"  APE rmse paloc {report['ape']['translation']['rmse']:.6f} evo {_evo_rmse(ape_out):.6f}"
        f" | RPE 1 frame rmse paloc {report['rpe']['translation'][0]['rmse']:.6f} evo "
        f"{_evo_rmse(rpe_out):.6f}"
    )


def surface_points(n: int, rng: np.random.Generator) -> np.ndarray:
    """Points on the faces of a 60 x 30 x 6 m box (a corridor-like building)."""
    dims = np.array([60.0, 30.0, 6.0])
    face = rng.integers(0, 6, n)
    axis, side = face // 2, face % 2
    p = rng.random((n, 3)) * dims
    p[np.arange(n), axis] = side * dims[axis]
    return p


def bench_map(n: int) -> None:
    rng = np.random.default_rng(1)
    ref = surface_points(n, rng)
    est = surface_points(n, rng) + rng.normal(0, 0.03, (n, 3))
    missing = (est[:, 0] > 50) & (est[:, 1] > 20)  # a region the estimate did not map
    est[missing] = surface_points(int(missing.sum()), rng) + 0.5
    t0, c0 = time.perf_counter(), time.process_time()
    ev = evaluate_maps(ref, est)
    wall, cpu = time.perf_counter() - t0, time.process_time() - c0
    print(
        f"## Map ACC/COM, {n} estimated vs {n} reference points, "
        f"{os.cpu_count()} cores (cKDTree workers=-1); the estimate misses one corner region "
        "(10 % of its points, re-drawn 0.5 m off the surfaces as outliers)"
    )
    print(
        f"paloc wall {wall:.2f} s, CPU {cpu:.2f} s (all threads)  ("
        + ", ".join(f"{k} {v:.2f} s" for k, v in ev.timings_s.items())
        + ")"
    )
    for row in ev.per_threshold:
        print(
            f"  tau {row['tau_m']:<5g} AC {row['ac_m']:.5f} m  COM {row['com']:.4f}  "
            f"coverage {row['coverage']:.4f}  F {row['f_score']:.4f}"
        )
    print(f"  Chamfer {ev.chamfer:.5f} m, fitness {ev.n_corr / ev.n_est:.4f}")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--poses", type=int, default=100_000)
    ap.add_argument("--points", type=int, default=5_000_000)
    ap.add_argument("--skip-map", action="store_true")
    ap.add_argument("--skip-trajectory", action="store_true")
    ap.add_argument("--process", action="store_true", help="only the whole-process comparison")
    args = ap.parse_args()
    print(f"load average before: {os.getloadavg()[0]:.2f} (other processes share the cores)")
    if args.process:
        bench_process(args.poses)
        print(f"load average after: {os.getloadavg()[0]:.2f}")
        return
    if not args.skip_trajectory:
        bench_trajectory(args.poses)
    if not args.skip_map:
        bench_map(args.points)
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    print(f"peak RSS {peak:.0f} MB; load average after: {os.getloadavg()[0]:.2f}")


if __name__ == "__main__":
    main()
