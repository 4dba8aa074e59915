"""Speed of ``paloc run`` end to end vs KISS-ICP alone on the same bags (16/64/128 beams).

Each measurement runs in its own process so that peak RSS is that run's. Reports frames/s,
ms per stage (deskew+odometry, map factor, graph) and peak memory; the load average at the
start is printed because the machine is shared.

    .venv/bin/python benchmarks/bench_engine_speed.py --seconds 12 --out /tmp/bench_engine
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
from pathlib import Path

LIDARS = ("vlp16", "os1-64", "os1-128")
PRESET = {"vlp16": "vlp16", "os1-64": "os1-64", "os1-128": "os1-128"}


def _child_paloc(seq: str, preset: str, out: str) -> dict:
    import resource
    import time

    from paloc.engine.pipeline import run

    t0 = time.perf_counter()
    r = run(Path(seq) / "sequence.bag", Path(seq) / "map.pcd", out, None, preset)
    wall = time.perf_counter() - t0
    t = r.run_info["timing"]
    return {
        "frames": r.frames,
        "wall_s": wall,
        "fps": r.frames / wall,
        "per_frame_ms": t["per_frame_ms"],
        "setup_s": t["read_setup_s"] + t["map_setup_s"],
        "smoothing_s": t["smoothing_s"],
        "peak_rss_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024,
    }


def _child_kiss(seq: str) -> dict:
    """KISS-ICP's own pipeline (its deskew, default config), scans decoded by our reader."""
    import resource
    import time

    import numpy as np
    from kiss_icp.config import KISSConfig
    from kiss_icp.kiss_icp import KissICP

    from paloc.io.bag_reader import SequenceReader

    reader = SequenceReader(Path(seq) / "sequence.bag")
    cfg = KISSConfig()
    cfg.data.max_range = 80.0
    cfg.mapping.voxel_size = 0.8
    cfg.registration.max_num_threads = 2
    odo = KissICP(cfg)
    n = 0
    t0 = time.perf_counter()
    for scan in reader.scans():
        times = scan.times / max(float(scan.times.max()), 1e-9)
        odo.register_frame(np.asarray(scan.points, np.float64), times)
        n += 1
    wall = time.perf_counter() - t0
    return {
        "frames": n,
        "wall_s": wall,
        "fps": n / wall,
        "peak_rss_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024,
    }


def measure(kind: str, *args: str) -> dict:
    here = str(Path(__file__).parent)
    code = (
        f"import json, sys; sys.path.insert(0, {here!r}); import bench_engine_speed as b; "
        f"print('RESULT' + json.dumps(b._child_{kind}(*sys.argv[1:])))"
    )
    out = subprocess.run(
        [sys.executable, "-c", code, *args], capture_output=True, text=True, check=True
    ).stdout
    line = next(ln for ln in out.splitlines() if ln.startswith("RESULT"))
    return json.loads(line[len("RESULT") :])


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, default=Path("/tmp/bench_engine"))
    ap.add_argument("--seconds", type=float, default=12.0)
    ap.add_argument("--lidars", nargs="*", default=list(LIDARS))
    args = ap.parse_args()
    sys.path.insert(0, str(Path(__file__).parent))
    from bench_engine import simulate

    print(f"load average at start: {os.getloadavg()}  cpus: {os.cpu_count()}")
    rows = []
    for lidar in args.lidars:
        seq = simulate("mcr", "handheld", lidar, args.seconds, 1, args.out)
        p = measure("paloc", str(seq), PRESET[lidar], str(seq / "out" / "speed"))
        k = measure("kiss", str(seq))
        rows.append((lidar, p, k))
        print(lidar, json.dumps(p), json.dumps(k), flush=True)
    print("\n| LiDAR | PALoc frames/s | KISS-ICP alone frames/s | deskew+odom ms | map ms | "
          "graph ms | total ms/frame | PALoc peak RSS MB | KISS peak RSS MB |")  # fmt: skip
    print("|---|---|---|---|---|---|---|---|---|")
    for lidar, p, k in rows:
        s = p["per_frame_ms"]
        print(
            f"| {lidar} | {p['fps']:.1f} | {k['fps']:.1f} | {s['ms_deskew_odom']:.1f} | "
            f"{s['ms_map']:.1f} | {s['ms_graph']:.1f} | {s['ms_total']:.1f} | "
            f"{p['peak_rss_mb']:.0f} | {k['peak_rss_mb']:.0f} |"
        )


if __name__ == "__main__":
    main()
