"""Speed of ``paloc run`` end to end vs KISS-ICP alone on the same bags (16/64/128 beams).

Each measurement runs in its own process so that peak RSS is that run's (VmHWM of the child:
``ru_maxrss`` survives exec and reported the parent's simulation instead). Reports frames/s
end to end, where the time goes (setup, initialisation, ms per frame and stage, batch pass +
marginals, map assembly, the rest: bag decoding and writing the outputs) and peak memory;
the load average before and after each measurement is printed because the machine is shared.

    .venv/bin/python benchmarks/bench_engine_speed.py --seconds 12 30 --out /tmp/bench_engine
    .venv/bin/python benchmarks/bench_engine_speed.py --seconds 60 --map-millions 5  # the target
    .venv/bin/python benchmarks/bench_engine_speed.py --losses --seconds 120  # through losses
    .venv/bin/python benchmarks/bench_engine_speed.py --lengths 60 1800 --lidars vlp16

``--losses``: the same sequences with their scans displaced for 1.2 s every 15 s (they fit
the map at the wrong place: tracking is lost, bridged or relocalised each time) and an impact
spike in the IMU every 3 s. It and ``--lengths`` print the per-frame cost of the first and
the last fifth of each run: a cost that grows with the sequence shows there.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time
from pathlib import Path

LIDARS = ("vlp16", "os1-64", "os1-128")
PRESET = {"vlp16": "vlp16", "os1-64": "os1-64", "os1-128": "os1-128"}


def _peak_rss_mb() -> float:
    """High-water RSS of this process image (VmHWM is reset by exec, ru_maxrss is not)."""
    for line in Path("/proc/self/status").read_text().splitlines():
        if line.startswith("VmHWM:"):
            return float(line.split()[1]) / 1024
    import resource

    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024


def _children_peak_rss_mb() -> float:
    """Peak RSS of this process's finished children: the front-end process (0 in line)."""
    import resource

    return resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss / 1024


def _child_paloc(seq: str, preset: str, out: str, map_file: str = "map.pcd") -> dict:
    import time

    from paloc.engine.pipeline import run

    t0 = time.perf_counter()
    r = run(Path(seq) / "sequence.bag", Path(seq) / map_file, out, None, preset)
    wall = time.perf_counter() - t0
    t = r.run_info["timing"]
    rows = [d for d in r.diagnostics if "ms_total" in d]
    first = rows[0]  # its ms_total can hold the start's confirmation
    in_first = (
        first["ms_total"] - first["ms_deskew_odom"] - first["ms_map"] - first["ms_graph"]
    ) / 1e3
    frames_s = sum(d["ms_total"] for d in rows) / 1e3 - in_first
    fifth = max(len(rows) // 5, 1)
    searches = [d["ms_search"] for d in r.diagnostics if "ms_search" in d]
    statuses = [d.get("status", "") for d in rows]
    init_s = t.get("initialisation_s", in_first)
    setup_s = t["read_setup_s"] + t["map_setup_s"]
    assembly_s = t.get("map_assembly_s", 0.0)
    return {
        "frames": r.frames,
        "wall_s": wall,
        "fps": r.frames / wall,
        "per_frame_ms": t["per_frame_ms"],
        "setup_s": setup_s,
        "init_s": init_s,
        "frames_s": frames_s,
        "smoothing_s": t["smoothing_s"],
        "assembly_s": assembly_s,
        "other_s": wall - setup_s - init_s - frames_s - t["smoothing_s"] - assembly_s,
        "peak_rss_mb": _peak_rss_mb(),
        "front_end_peak_rss_mb": _children_peak_rss_mb(),
        "map_points": r.run_info["map_points"],
        "map_cache": r.run_info["map_cache"],
        # per-frame cost at the start and at the end of the run (the first row excluded: it
        # can hold the start's confirmation)
        "first_fifth_ms": _stage_means(rows[1 : fifth + 1]),
        "last_fifth_ms": _stage_means(rows[-fifth:]),
        "seconds": float(r.stamps[-1] - r.stamps[0]) if r.frames > 1 else 0.0,
        "searches_ms": sorted(searches),
        "events": [e["event"] for e in r.run_info["events"]],
        "not_certified": sum(s != "certified" for s in statuses),
        "verdict": r.run_info["quality"]["verdict"],
    }


STAGES = ("ms_deskew_odom", "ms_map", "ms_graph", "ms_total")


def _stage_means(rows: list[dict]) -> dict:
    return {k: sum(d[k] for d in rows) / max(len(rows), 1) for k in STAGES}


def dense_map(seq: Path, millions: float) -> str:
    """The sequence's prior map resampled to ``millions`` of points (cached file): each point
    repeated with 3 mm of Gaussian scatter, as a denser scan of the same site would give."""
    import numpy as np

    from paloc.io.point_clouds import read_pcd_xyz, write_pcd

    name = f"map-{millions:g}M.pcd"
    if not (seq / name).exists():
        base = read_pcd_xyz(seq / "map.pcd")
        n = int(millions * 1e6)
        rng = np.random.default_rng(0)
        out = np.empty((n, 3), dtype=np.float32)
        for s in range(0, n, 5_000_000):  # in chunks: 50 M points are 1.2 GB as float64
            idx = rng.integers(0, len(base), min(5_000_000, n - s))
            out[s : s + len(idx)] = base[idx] + rng.normal(scale=0.003, size=(len(idx), 3))
        write_pcd(seq / name, out)
    return name


def _child_kiss(seq: str) -> dict:
    """KISS-ICP's own pipeline (its deskew, default config), scans decoded by our reader."""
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
        "peak_rss_mb": _peak_rss_mb(),
    }


def warm_map_cache(map_path: Path, preset: str) -> None:
    """Build the map's structure into the cache (if it is not there) before a measurement:
    the table is about the run a lab does on a site it has mapped before."""
    from paloc.engine.config_loader import load_config
    from paloc.engine.inputs import prior_map

    prior_map(map_path, load_config(None, preset))


def _busy_cpu_s() -> float:
    """CPU seconds spent by everything on the machine so far (/proc/stat, all cores)."""
    fields = [float(v) for v in Path("/proc/stat").read_text().split("\n")[0].split()[1:]]
    idle = fields[3] + (fields[4] if len(fields) > 4 else 0.0)
    return (sum(fields[:8]) - idle) / os.sysconf("SC_CLK_TCK")


def measure(kind: str, *args: str) -> dict:
    """Run one measurement in a child; also the child's CPU seconds and, from /proc/stat,
    the cores other jobs kept busy meanwhile (the load average lags by minutes)."""
    here = str(Path(__file__).parent)
    code = (
        f"import json, sys; sys.path.insert(0, {here!r}); import bench_engine_speed as b; "
        f"print('RESULT' + json.dumps(b._child_{kind}(*sys.argv[1:])))"
    )
    busy0, child0, t0 = _busy_cpu_s(), os.times(), time.perf_counter()
    out = subprocess.run(
        [sys.executable, "-c", code, *args], capture_output=True, text=True, check=True
    ).stdout
    wall, child1 = time.perf_counter() - t0, os.times()
    own = (child1.children_user - child0.children_user) + (
        child1.children_system - child0.children_system
    )
    line = next(ln for ln in out.splitlines() if ln.startswith("RESULT"))
    result = json.loads(line[len("RESULT") :])
    result["cpu_s"] = own
    result["others_cores"] = max(_busy_cpu_s() - busy0 - own, 0.0) / wall
    return result


def _load() -> str:
    return " ".join(f"{v:.1f}" for v in os.getloadavg())


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, default=Path("/tmp/bench_engine"))
    ap.add_argument("--seconds", type=float, nargs="+", default=[12.0])
    ap.add_argument("--lidars", nargs="*", default=list(LIDARS))
    ap.add_argument("--no-kiss", action="store_true", help="skip the KISS-ICP-alone runs")
    ap.add_argument(
        "--map-millions",
        type=float,
        default=None,
        metavar="MILLIONS",
        help="run against the sequence's map resampled to this many million points (structure "
        "cached by a first run, as a lab's second run on its site finds it)",
    )
    ap.add_argument(
        "--map-points",
        type=float,
        nargs="*",
        default=[],
        metavar="MILLIONS",
        help="only the map-size study: the first LiDAR's sequence against maps of these sizes, "
        "each run twice (map cache cold, then warm)",
    )
    ap.add_argument("--plot", type=Path, default=None, help="map-size study: draw it to this PNG")
    ap.add_argument(
        "--lengths",
        type=float,
        nargs="*",
        default=[],
        metavar="SECONDS",
        help="only the length study: the first LiDAR on mcr clips of these lengths against a "
        "map of --map-points[0] million points (warm cache): peak RSS and frames/s",
    )
    ap.add_argument("--losses", action="store_true", help="only the forced-losses case")
    args = ap.parse_args()
    sys.path.insert(0, str(Path(__file__).parent))
    from bench_engine import simulate

    print(f"cpus: {os.cpu_count()}")
    if args.losses:
        losses(args, simulate)
        return
    if args.lengths:
        lengths(args, simulate)
        return
    if args.map_points:
        map_sizes(args, simulate)
        return
    rows = []
    for seconds in args.seconds:
        for lidar in args.lidars:
            seq = simulate("mcr", "handheld", lidar, seconds, 1, args.out)
            name = "map.pcd" if args.map_millions is None else dense_map(seq, args.map_millions)
            warm_map_cache(seq / name, PRESET[lidar])
            before = _load()
            p = measure("paloc", str(seq), PRESET[lidar], str(seq / "out" / "speed"), name)
            after = _load()
            k = None if args.no_kiss else measure("kiss", str(seq))
            rows.append((seconds, lidar, p, k, before, after))
            print(lidar, seconds, before, after, json.dumps(p), json.dumps(k), flush=True)
    print("\n| LiDAR | clip s | map points | PALoc frames/s (end to end) | x real time | "
          "KISS-ICP alone frames/s | engine time / KISS time | deskew+odom ms | map ms | "
          "graph ms | total ms/frame | PALoc peak RSS MB | "
          "KISS peak RSS MB | load avg (1 min) before/after | cores busy with other jobs | "
          "PALoc CPU s |")  # fmt: skip
    print("|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|")
    for seconds, lidar, p, k, before, after in rows:
        s = p["per_frame_ms"]
        kf = "-" if k is None else f"{k['fps']:.1f}"
        km = "-" if k is None else f"{k['peak_rss_mb']:.0f}"
        ratio = "-" if k is None else f"{k['fps'] / p['fps']:.2f}"
        print(
            f"| {lidar} | {seconds:.0f} | {p['map_points']['raw'] / 1e6:.1f} M | {p['fps']:.1f} | "
            f"{seconds / p['wall_s']:.2f} | {kf} | {ratio} | {s['ms_deskew_odom']:.1f} | "
            f"{s['ms_map']:.1f} | {s['ms_graph']:.1f} | {s['ms_total']:.1f} | "
            f"{p['peak_rss_mb']:.0f} | {km} | {before.split()[0]} / {after.split()[0]} | "
            f"{p['others_cores']:.1f} | {p['cpu_s']:.1f} |"
        )
    print("\nWhere the wall time goes (s):\n")
    print("| LiDAR | clip s | frames | wall | setup (bag, map, normals, KD-tree) | "
          "initialisation | per-frame loop | batch LM + marginals | map assembly | "
          "rest (decode, outputs) |")  # fmt: skip
    print("|---|---|---|---|---|---|---|---|---|---|")
    for seconds, lidar, p, _, _, _ in rows:
        print(
            f"| {lidar} | {seconds:.0f} | {p['frames']} | {p['wall_s']:.2f} | "
            f"{p['setup_s']:.2f} | {p['init_s']:.2f} | {p['frames_s']:.2f} | "
            f"{p['smoothing_s']:.2f} | {p['assembly_s']:.2f} | {p['other_s']:.2f} |"
        )


def map_sizes(args, simulate) -> None:
    """Per-frame time and setup against map size, cold and warm map cache."""
    import shutil

    lidar = args.lidars[0]
    seq = simulate("mcr", "handheld", lidar, args.seconds[0], 1, args.out)
    cache = args.out / "map-cache"
    os.environ["PALOC_MAP_CACHE"] = str(cache)
    rows = []
    for millions in args.map_points:
        name = dense_map(seq, millions)
        shutil.rmtree(cache, ignore_errors=True)
        for state in ("cold", "warm"):
            before = _load()
            p = measure("paloc", str(seq), PRESET[lidar], str(seq / "out" / "maps"), name)
            rows.append((millions, state, p, before, _load()))
            print(millions, state, json.dumps(p), flush=True)
    if args.plot:
        plot_map_sizes([(m, state, p) for m, state, p, _, _ in rows], args.plot)
    print(f"\n{lidar}, {args.seconds[0]:.0f} s clip (mcr, handheld):\n")
    print("| map points | after downsampling | map cache | setup s | ms/frame | frames/s | wall s "
          "| peak RSS MB | load avg before/after | cores busy with other jobs |")  # fmt: skip
    print("|---|---|---|---|---|---|---|---|---|---|")
    for _, state, p, before, after in rows:
        m = p["map_points"]
        print(
            f"| {m['raw'] / 1e6:.1f} M | {m['downsampled'] / 1e6:.2f} M | {state} | "
            f"{p['setup_s']:.2f} | {p['per_frame_ms']['ms_total']:.1f} | {p['fps']:.1f} | "
            f"{p['wall_s']:.1f} | {p['peak_rss_mb']:.0f} | {before.split()[0]} / "
            f"{after.split()[0]} | {p['others_cores']:.1f} |"
        )


def plot_map_sizes(rows: list[tuple[float, str, dict]], path: Path) -> None:
    """ms per frame and setup seconds against map points, cold and warm map cache."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (left, right) = plt.subplots(1, 2, figsize=(9, 3.4), dpi=110)
    for state, colour in (("cold", "#c0392b"), ("warm", "#2471a3")):
        pick = [(m, p) for m, s, p in rows if s == state]
        x = [m for m, _ in pick]
        left.plot(x, [p["per_frame_ms"]["ms_total"] for _, p in pick], "o-", color=colour,
                  label=f"map cache {state}")  # fmt: skip
        right.plot(x, [p["setup_s"] for _, p in pick], "o-", color=colour, label=state)
    for ax, title in ((left, "ms per frame"), (right, "setup s (map load + structure)")):
        ax.set_xscale("log")
        ax.set_xlabel("prior map points (millions)")
        ax.set_title(title, fontsize=10)
        ax.grid(alpha=0.3)
        ax.set_ylim(bottom=0)
    left.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path)


LOSS_EVERY, LOSS_FRAMES = 150, 12  # frames (10 Hz): 1.2 s displaced every 15 s


def losses(args, simulate) -> None:
    """Per-frame cost, searches and real-time factor through forced losses."""
    sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))
    from helpers.engine import fault_bag

    rows = []
    for seconds in args.seconds:
        for lidar in args.lidars:
            seq = simulate("mcr", "handheld", lidar, seconds, 1, args.out)
            dst = seq.parent / f"{seq.name}-losses"
            if not (dst / "sequence.bag").exists():
                frames = int(seconds * 10)
                bursts = [(a, a + LOSS_FRAMES) for a in range(LOSS_EVERY, frames, LOSS_EVERY)]
                imu = {"spikes": max(int(seconds / 3), 1), "clip": None}
                fault_bag(seq, dst, bursts=bursts, imu=imu)
                (dst / "map.pcd").unlink(missing_ok=True)
                (dst / "map.pcd").symlink_to(seq / "map.pcd")
            warm_map_cache(dst / "map.pcd", PRESET[lidar])
            before = _load()
            p = measure("paloc", str(dst), PRESET[lidar], str(dst / "out" / "speed"))
            rows.append((seconds, lidar, p, before, _load()))
            print(lidar, seconds, json.dumps(p), flush=True)
    print("\nForced losses (scans displaced 1.2 s every 15 s, an IMU spike every 3 s):\n")
    print("| LiDAR | clip s | frames | events | frames not certified | searches: n, median, "
          "max ms | ms/frame first fifth (graph) | last fifth (graph) | last / first | "
          "x real time | peak RSS MB | load avg before/after |")  # fmt: skip
    print("|---|---|---|---|---|---|---|---|---|---|---|---|")
    for seconds, lidar, p, before, after in rows:
        print(f"| {lidar} | {seconds:.0f} | {p['frames']} | {_events(p)} | "
              f"{p['not_certified']} | {_searches(p)} | {_fifths(p)} | "
              f"{p['seconds'] / p['wall_s']:.2f} | {p['peak_rss_mb']:.0f} | "
              f"{before.split()[0]} / {after.split()[0]} |")  # fmt: skip


def _events(p: dict) -> str:
    kinds = sorted(set(p["events"]))
    return ", ".join(f"{p['events'].count(k)} {k}" for k in kinds) or "none"


def _searches(p: dict) -> str:
    ms = p["searches_ms"]
    return f"{len(ms)}, {ms[len(ms) // 2]:.0f}, {ms[-1]:.0f}" if ms else "0"


def _fifths(p: dict) -> str:
    """First and last fifth's ms per frame (graph stage), and their ratio."""
    a, b = p["first_fifth_ms"], p["last_fifth_ms"]
    return (f"{a['ms_total']:.1f} ({a['ms_graph']:.1f}) | {b['ms_total']:.1f} "
            f"({b['ms_graph']:.1f}) | {b['ms_total'] / a['ms_total']:.2f}")  # fmt: skip


def lengths(args, simulate) -> None:
    """Peak RSS and speed against sequence length, one map (its structure cached)."""
    lidar, millions = args.lidars[0], (args.map_points or [20.0])[0]
    os.environ["PALOC_MAP_CACHE"] = str(args.out / "map-cache")
    rows = []
    for seconds in args.lengths:
        seq = simulate("mcr", "handheld", lidar, seconds, 1, args.out)
        name = dense_map(seq, millions)
        warm_map_cache(seq / name, PRESET[lidar])
        before = _load()
        p = measure("paloc", str(seq), PRESET[lidar], str(seq / "out" / "length"), name)
        rows.append((seconds, p, before, _load()))
        print(seconds, json.dumps(p), flush=True)
    print(f"\n{lidar}, mcr handheld, {millions:g} M-point map (structure cached):\n")
    print("| clip s | frames | wall s | frames/s | x real time | ms/frame | ms/frame first "
          "fifth (graph) | last fifth (graph) | last / first | peak RSS MB | "
          "front-end process peak RSS MB | load avg before/after | "
          "cores busy with other jobs |")  # fmt: skip
    print("|---|---|---|---|---|---|---|---|---|---|---|---|---|")
    for seconds, p, before, after in rows:
        print(
            f"| {seconds:.0f} | {p['frames']} | {p['wall_s']:.0f} | {p['fps']:.1f} | "
            f"{seconds / p['wall_s']:.2f} | {p['per_frame_ms']['ms_total']:.1f} | {_fifths(p)} | "
            f"{p['peak_rss_mb']:.0f} | {p['front_end_peak_rss_mb']:.0f} | {before.split()[0]} / "
            f"{after.split()[0]} | {p['others_cores']:.1f} |"
        )


if __name__ == "__main__":
    main()
