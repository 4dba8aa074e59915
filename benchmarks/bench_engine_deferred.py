"""Deferred initialisation: sequences that start motionless inside the featureless passage.

One scan there fits anywhere along the passage (and as its mirror), so the first frame is
refused and the run is tracked from a candidate until a later scan is placed in the map.
For each start (arc length along the corridor loop; x is where that lands), a handheld VLP-16
sequence is simulated and run end to end; printed: where the run was placed (frame, x), the
shift it applied, the error of the first pose, ATE (no alignment) and wall time.

    .venv/bin/python benchmarks/bench_engine_deferred.py --starts 20 27 35 --seconds 30
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, default=Path("/tmp/bench_engine"))
    ap.add_argument("--starts", type=float, nargs="*", default=[20.0, 27.0, 35.0])
    ap.add_argument("--seconds", type=float, default=30.0)
    ap.add_argument("--lidar", default="vlp16")
    args = ap.parse_args()
    sys.path.insert(0, str(Path(__file__).parent))
    from bench_engine import PRESET, errors, imu_overrides

    from paloc.engine.config_loader import load_config
    from paloc.engine.pipeline import run
    from paloc.errors import PalocError
    from paloc.io.trajectory_io import read_tum
    from paloc.sim.simulate import SimConfig, simulate_sequence

    print("| start x m | method | placed at frame (x m) | shift m | first pose err cm | "
          "ATE cm | max cm | wall s |")  # fmt: skip
    print("|---|---|---|---|---|---|---|---|")
    for s in args.starts:
        seq = args.out / "sim" / f"corridor-start{s:g}-{args.lidar}-{args.seconds:g}s"
        if not (seq / "metadata.json").exists():
            cfg = SimConfig(scene="corridor", platform="handheld", lidar=args.lidar,
                            seconds=args.seconds, seed=2, path_start=s, speed=1.3)  # fmt: skip
            simulate_sequence(cfg, seq)
        gt = read_tum(seq / "gt_scans.tum")
        x0 = float(gt.positions[0, 0])
        cfg = load_config(None, PRESET[args.lidar], imu_overrides(seq))
        t0 = time.perf_counter()
        try:
            r = run(seq / "sequence.bag", seq / "map.pcd", seq / "out", cfg)
        except PalocError as error:
            print(f"| {x0:.1f} | refused: {error} | | | | | | {time.perf_counter() - t0:.0f} |")
            continue
        wall = time.perf_counter() - t0
        init = r.run_info["initialisation"]
        d = init.get("deferred", {})
        placed = f"{d['frame']} ({gt.positions[d['frame'], 0]:.1f})" if d else "-"
        shift = f"{d['shift_m']:.2f}" if d else "-"
        first = np.linalg.norm(r.poses[0][:3, 3] - gt.positions[0]) * 100
        e = errors(gt, read_tum(seq / "out" / "trajectory.tum"), "none")
        ate, ate_max = e["ate"] * 100, e["ate_max"] * 100
        print(f"| {x0:.1f} | {init['method']} | {placed} | {shift} | {first:.1f} | {ate:.2f} | "
              f"{ate_max:.2f} | {wall:.0f} |", flush=True)  # fmt: skip


if __name__ == "__main__":
    main()
