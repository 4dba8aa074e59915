"""Poses at any stamp: the error of ``paloc export`` at 200 Hz against the simulator's exact
IMU-rate poses, IMU propagation vs SE(3) interpolation between the 10 Hz LiDAR frames.

For each sequence (simulated, so the truth is exact at every IMU sample) two run directories
are exported at 200 Hz: one whose frame poses are the simulator's exact poses (the error of
resampling alone) and the engine's own run with the defaults (the error a user gets). Errors
are over certified stamps; the time is the whole export (reading the run and the bag's IMU,
resampling, writing the CSV with sigmas).

    .venv/bin/python benchmarks/bench_export.py --write-docs
"""

from __future__ import annotations

import argparse
import os
import platform
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))
from helpers.export_runs import truth_run  # noqa: E402
from paloc.export.deliver import ExportRequest, deliver  # noqa: E402
from paloc.io.trajectory_io import read_tum  # noqa: E402

DOCS = Path(__file__).resolve().parents[1] / "docs" / "export.md"
START, END = "<!-- bench:start -->", "<!-- bench:end -->"
SEQUENCES = (  # name, simulate arguments, preset
    (
        "mcr handheld, VLP-16, IMU 200 Hz",
        ["--scene", "mcr", "--lidar", "vlp16", "--imu-rate", "200"],
        "vlp16",
    ),
    (
        "campus handheld 2 m/s, OS1-64, IMU 400 Hz",
        ["--scene", "campus", "--lidar", "os1-64", "--speed", "2.0"],
        "os1-64",
    ),
    (
        "multilevel quadruped, VLP-16, IMU 250 Hz",
        [
            "--scene",
            "multilevel",
            "--platform",
            "quadruped",
            "--lidar",
            "vlp16",
            "--imu-rate",
            "250",
        ],
        "vlp16",
    ),
)


def errors(path: Path, truth, certified_only: bool = True) -> tuple[float, float, float, float]:
    """(median mm, max mm, median deg, max deg) of the exported CSV against the truth."""
    rows = [r.split(",") for r in path.read_text().splitlines() if not r.startswith("#")][1:]
    data = np.array([[float(v) for v in r[:8]] for r in rows])
    keep = np.array([r[14] == "certified" for r in rows]) if certified_only else slice(None)
    t, p, q = data[keep, 0], data[keep, 1:4], data[keep, 4:8]
    exact = truth.interpolate(t)
    from scipy.spatial.transform import Rotation

    mm = 1000 * np.linalg.norm(p - exact.positions, axis=1)
    deg = np.degrees(
        np.linalg.norm((Rotation.from_quat(q).inv() * exact.rotations).as_rotvec(), axis=1)
    )
    return float(np.median(mm)), float(mm.max()), float(np.median(deg)), float(deg.max())


def bench(name: str, args: list[str], preset: str, seconds: float, work: Path) -> list[dict]:
    exe = Path(sys.executable).with_name("paloc")
    sim = work / "sim"
    subprocess.run([str(exe), "simulate", "--out", str(sim), "--seconds", str(seconds), *args],
                   check=True, capture_output=True)  # fmt: skip
    run = work / "run"
    subprocess.run([str(exe), "run", str(sim / "sequence.bag"), "--map", str(sim / "map.pcd"),
                    "--out", str(run), "--preset", preset], capture_output=True)  # fmt: skip
    files = {"bag_ros1": sim / "sequence.bag", "gt_scans": sim / "gt_scans.tum",
             "metadata": sim / "metadata.json"}  # fmt: skip
    exact_frames = truth_run(work / "exact", files)
    truth = read_tum(sim / "gt_imu.tum")
    out = []
    runs = [(exact_frames, "exact")]
    if (run / "trajectory.tum").is_file():
        runs.append((run, "engine"))
    else:  # said in the table, not hidden
        print(f"{name}: the engine's run wrote no trajectory", flush=True)
    for frames, label in runs:
        for use_imu in (True, False):
            t0 = time.perf_counter()
            csv = work / f"{label}_{use_imu}.csv"
            result = deliver(
                frames, csv, ExportRequest(rate=200.0, fmt="csv", use_imu=use_imu)
            ).result
            seconds_taken = time.perf_counter() - t0
            med, mx, dmed, dmx = errors(csv, truth)
            out.append({
                "sequence": name, "frames": label, "between": "IMU" if use_imu else "interpolation",
                "poses": len(result.trajectory), "certified": result.certified_share,
                "median_mm": med, "max_mm": mx, "median_deg": dmed, "max_deg": dmx,
                "export_s": seconds_taken,
            })  # fmt: skip
            print(out[-1], flush=True)
    return out


def table(rows: list[dict]) -> str:
    head = (
        "| sequence | frame poses | between frames | poses at 200 Hz | certified "
        "| error median / max (mm) | rotation median / max (deg) | export (s) |\n"
        "|---|---|---|---:|---:|---:|---:|---:|\n"
    )
    return head + "".join(
        f"| {r['sequence']} | {r['frames']} | {r['between']} | {r['poses']} | "
        f"{100 * r['certified']:.1f} % | {r['median_mm']:.2f} / {r['max_mm']:.2f} | "
        f"{r['median_deg']:.3f} / {r['max_deg']:.3f} | {r['export_s']:.2f} |\n"
        for r in rows
    )


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--seconds", type=float, default=30.0)
    ap.add_argument("--write-docs", action="store_true")
    args = ap.parse_args()
    load = os.getloadavg()
    rows: list[dict] = []
    for name, sim_args, preset in SEQUENCES:
        with tempfile.TemporaryDirectory(prefix="paloc-bench-export-") as tmp:
            rows += bench(name, sim_args, preset, args.seconds, Path(tmp))
    load_after = os.getloadavg()
    stamp = time.strftime("%Y-%m-%d")
    commit = subprocess.run(
        ["git", "rev-parse", "--short", "HEAD"], capture_output=True, text=True
    ).stdout.strip()
    text = (
        f"Measured {stamp} at commit {commit} on {platform.machine()} ({os.cpu_count()} cores), "
        f"{args.seconds:.0f} s sequences, load average {load[0]:.1f} before and "
        f"{load_after[0]:.1f} after (a robustness benchmark ran beside it):\n\n" + table(rows)
    )
    print(text)
    if args.write_docs:
        doc = DOCS.read_text()
        a, b = doc.index(START) + len(START), doc.index(END)
        DOCS.write_text(doc[:a] + "\n" + text + doc[b:])


if __name__ == "__main__":
    main()
