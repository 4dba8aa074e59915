"""Simulator throughput: LiDAR sweeps per second, and ``paloc simulate`` wall time per scene.

Part 1 times ``LidarSimulator.sweep`` (pose per point/column, one ``cast_rays`` call, packing
into the driver layout) for an OS1-128 with 1024 columns and a VLP-16, in the mcr and campus
scenes, while the handheld rig walks. Part 2 runs the ``paloc simulate`` CLI (a subprocess, so
the time includes start-up and imports) for a ``--seconds`` sequence in every scene, writing a
ROS1 bag and the TLS prior map; ``--lidars`` picks the models of part 2.
``--write-docs`` replaces the results section of docs/simulator.md.

    .venv/bin/python benchmarks/bench_simulate.py --write-docs
"""

from __future__ import annotations

import argparse
import json
import platform
import re
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from provenance import Provenance

from paloc.sim.lidar import LidarSimulator
from paloc.sim.lidar_models import get_model
from paloc.sim.scenes import build_scene
from paloc.sim.simulate import SimConfig, build_trajectory, extrinsic_matrix

DOCS = Path(__file__).resolve().parents[1] / "docs" / "simulator.md"
START, END = "<!-- bench:start -->", "<!-- bench:end -->"
SCENES = ("mcr", "corridor", "multilevel", "campus")


def bench_sweeps(lidar: str, columns: int | None, scene: str, n: int) -> dict:
    cfg = SimConfig(scene=scene, lidar=lidar, columns=columns, seconds=20.0)
    sc = build_scene(scene)
    traj, _ = build_trajectory(cfg, sc)
    model = get_model(lidar, columns)
    T = extrinsic_matrix(cfg.extrinsic_xyz, cfg.extrinsic_rpy_deg)
    sim = LidarSimulator(model, sc.raycaster("world"), traj, T)
    sim.sweep(4.0, 40)  # warm-up
    t0 = time.perf_counter()
    points = 0
    for k in range(n):
        points += len(sim.sweep(4.0 + 0.1 * (k % 100), 40 + k).t)
    dt = time.perf_counter() - t0
    return {
        "lidar": f"{lidar} ({model.beams}x{model.columns})",
        "scene": scene,
        "scans_per_s": n / dt,
        "ms_per_scan": 1000 * dt / n,
        "points_per_scan": points / n,
    }


def bench_cli(scene: str, lidar: str, seconds: float, workdir: Path) -> dict:
    out = workdir / f"{scene}_{lidar}"
    exe = Path(sys.executable).with_name("paloc")
    cmd = [str(exe), "simulate", "--scene", scene, "--lidar", lidar, "--seconds", str(seconds),
           "--out", str(out), "--overwrite"]  # fmt: skip
    t0 = time.perf_counter()
    subprocess.run(cmd, check=True, capture_output=True)
    dt = time.perf_counter() - t0
    meta = json.loads((out / "metadata.json").read_text())
    size = sum(p.stat().st_size for p in out.rglob("*") if p.is_file())
    shutil.rmtree(out)
    return {
        "scene": scene,
        "lidar": lidar,
        "seconds": seconds,
        "wall_s": dt,
        "scans": meta["num_scans"],
        "map_points": meta["map"]["points"],
        "output_mb": size / 1e6,
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--sweeps", type=int, default=30, help="sweeps timed per model")
    ap.add_argument("--seconds", type=float, default=20.0, help="sequence length of part 2")
    ap.add_argument("--lidars", default="vlp16,os1-128", help="models for part 2")
    ap.add_argument("--write-docs", action="store_true")
    args = ap.parse_args()
    measured = Provenance()

    rows = []
    for lidar, cols in (("os1-128", 1024), ("vlp16", None)):
        for scene in ("mcr", "campus"):
            r = bench_sweeps(lidar, cols, scene, args.sweeps)
            rows.append(r)
            print(
                f"{r['lidar']:<22} {scene:<8} {r['scans_per_s']:6.1f} scans/s "
                f"({r['ms_per_scan']:.0f} ms, {r['points_per_scan']:.0f} points)",
                flush=True,
            )
    runs = []
    with tempfile.TemporaryDirectory() as tmp:
        for lidar in args.lidars.split(","):
            for scene in SCENES:
                r = bench_cli(scene, lidar, args.seconds, Path(tmp))
                runs.append(r)
                print(
                    f"paloc simulate --scene {scene:<10} --lidar {lidar:<8} "
                    f"--seconds {args.seconds:g}: {r['wall_s']:6.1f} s  ({r['scans']} scans, "
                    f"map {r['map_points']} points, {r['output_mb']:.0f} MB)",
                    flush=True,
                )

    lines = [
        START,
        f"{measured.line()} Python {platform.python_version()}, "
        f"`benchmarks/bench_simulate.py --sweeps {args.sweeps} --seconds {args.seconds:g}`.",
        "",
        "| LiDAR | scene | scans/s | ms/scan | points/scan |",
        "|---|---|---|---|---|",
    ]
    lines += [
        f"| {r['lidar']} | {r['scene']} | {r['scans_per_s']:.1f} | {r['ms_per_scan']:.0f} | "
        f"{r['points_per_scan']:.0f} |"
        for r in rows
    ]
    lines += [
        "",
        f"`paloc simulate` for {args.seconds:g} s (handheld, ROS1 bag + TLS map, wall time "
        "including start-up):",
        "",
        "| scene | LiDAR | wall s | scans | map points | output MB |",
        "|---|---|---|---|---|---|",
    ]
    lines += [
        f"| {r['scene']} | {r['lidar']} | {r['wall_s']:.1f} | {r['scans']} | "
        f"{r['map_points']} | {r['output_mb']:.0f} |"
        for r in runs
    ]
    lines.append(END)
    block = "\n".join(lines)
    print(block)
    if args.write_docs and DOCS.exists():
        text = DOCS.read_text()
        pattern = re.escape(START) + ".*?" + re.escape(END)
        DOCS.write_text(re.sub(pattern, lambda _: block, text, flags=re.S))
        print(f"updated {DOCS}")


if __name__ == "__main__":
    main()
