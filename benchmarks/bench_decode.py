"""Decoding throughput of SequenceReader for a 128-beam Ouster bag in each format.

``--source sim`` (default): ``paloc.sim.simulate_sequence`` renders an OS1-128 x 1024 sequence
(ouster layout, 48 B/point, ~6.3 MB per message, 400 Hz IMU) of ``--seconds`` and writes it as
ROS1, MCAP and SQLite bags in one pass. ``--source synth``: ``--scans`` random organized sweeps
of the same layout and ``--imu`` samples, written with ``BagWriter`` (also times writing).
Then, per format: raw iteration (bag library only), ``scans()`` (deserialize +
``decode_pointcloud2``) and ``imu()``, best of ``--repeat``, and the peak traced memory of
``scans()``. ``--write-docs`` replaces the results section of docs/readers.md.

    .venv/bin/python benchmarks/bench_decode.py --seconds 7.3 --write-docs
"""

from __future__ import annotations

import argparse
import platform
import re
import tempfile
import time
import tracemalloc
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from paloc.io.bag_reader import SequenceReader
from paloc.io.bag_writer import BagWriter
from paloc.sim.point_layouts import pack_points

ROWS, COLS, PERIOD, IMU_HZ = 128, 1024, 0.1, 200
T0_NS = 1_700_000_000_000_000_000
DOCS = Path(__file__).resolve().parents[1] / "docs" / "readers.md"
START, END = "<!-- bench:start -->", "<!-- bench:end -->"
NAMES = {"ros1": "sequence.bag", "mcap": "sequence_mcap", "sqlite": "sequence_sqlite"}


def synth_sweep(index: int, rng: np.random.Generator) -> np.ndarray:
    """An organized 128 x 1024 sweep of random ranges with 3 % non-returns."""
    az = np.pi - 2 * np.pi * np.arange(COLS) / COLS
    el = np.deg2rad(np.linspace(22.5, -22.5, ROWS))[:, None]
    r = rng.uniform(1.0, 40.0, (ROWS, COLS))
    xyz = np.stack([r * np.cos(el) * np.cos(az), r * np.cos(el) * np.sin(az), r * np.sin(el)], -1)
    xyz[rng.random((ROWS, COLS)) < 0.03] = np.nan
    t_col = np.arange(COLS) / COLS * PERIOD
    return pack_points("ouster", xyz, t_col, T0_NS * 1e-9 + index * PERIOD, intensity=r)


def write_synth(path: Path, fmt: str, scans: int, n_imu: int) -> float:
    """Write a synthetic bag; returns the seconds it took."""
    rng = np.random.default_rng(0)
    t = time.perf_counter()
    with BagWriter(path, fmt) as writer:
        for i in range(scans):
            cloud = synth_sweep(i, rng)
            writer.write_pointcloud2("/os/points", T0_NS + i * 100_000_000, "os_lidar", cloud)
        writer.write_imu_batch(
            "/os/imu",
            T0_NS + np.arange(n_imu) * (1_000_000_000 // IMU_HZ),
            "os_imu",
            rng.normal(0, 0.1, (n_imu, 3)) + [0, 0, 9.81],
            rng.normal(0, 0.01, (n_imu, 3)),
        )
    return time.perf_counter() - t


def simulate(out: Path, formats: list[str], seconds: float) -> float:
    """Simulate one OS1-128 sequence into all formats; returns the seconds it took."""
    from paloc.sim.simulate import SimConfig, simulate_sequence

    t = time.perf_counter()
    config = SimConfig(
        lidar="os1-128", columns=COLS, seconds=seconds, formats=formats, write_map=False
    )
    simulate_sequence(config, out)
    return time.perf_counter() - t


def best_of(repeat: int, func: Callable[[], Any]) -> tuple[float, Any]:
    """Shortest wall time of ``repeat`` runs (the machine is shared) and the last result."""
    times, result = [], None
    for _ in range(repeat):
        t = time.perf_counter()
        result = func()
        times.append(time.perf_counter() - t)
    return min(times), result


def measure(path: Path, fmt: str, repeat: int) -> dict:
    with SequenceReader(path) as reader:
        info = reader.info()
        topic = info.lidar_topic
        raw_s, nbytes = best_of(repeat, lambda: sum(len(r) for _, _, r in reader._raw_bytes(topic)))
        scan_s, points = best_of(repeat, lambda: sum(len(s) for s in reader.scans()))
        imu_s, imu = best_of(repeat, reader.imu)

        tracemalloc.start()
        for _ in reader.scans(stop=info.start + 5 * PERIOD):
            pass
        peak = tracemalloc.get_traced_memory()[1]
        tracemalloc.stop()
    return {
        "format": fmt,
        "scans": info.scan_count,
        "imu": len(imu),
        "MB": nbytes / 1e6,
        "raw_MBps": nbytes / 1e6 / raw_s,
        "decode_MBps": nbytes / 1e6 / scan_s,
        "scans_per_s": info.scan_count / scan_s,
        "Mpts_per_s": points / 1e6 / scan_s,
        "peak_MB": peak / 1e6,
        "imu_per_s": len(imu) / imu_s,
    }


def table(rows: list[dict], source: str, repeat: int) -> str:
    r0 = rows[0]
    what = "simulated OS1-128 (paloc.sim)" if source == "sim" else "synthetic random sweeps"
    head = (
        f"{what}: {r0['scans']} scans of {ROWS} x {COLS} points (ouster layout, 48 B/point, "
        f"{r0['MB'] / r0['scans']:.1f} MB/scan) and {r0['imu']} IMU messages. Python "
        f"{platform.python_version()}, {platform.machine()}, 1 process, bag in the page cache "
        f"(written just before), best of {repeat} reads on a shared 2-core machine.\n\n"
        "| format | PointCloud2 MB | write MB/s | raw read MB/s | decode MB/s | scans/s "
        "| Mpoints/s | peak MB (scans) | IMU msgs/s |\n|---|---|---|---|---|---|---|---|---|\n"
    )
    lines = [
        f"| {r['format']} | {r['MB']:.0f} | {r.get('write', '-')} | {r['raw_MBps']:.0f} "
        f"| {r['decode_MBps']:.0f} | {r['scans_per_s']:.1f} | {r['Mpts_per_s']:.1f} "
        f"| {r['peak_MB']:.0f} | {r['imu_per_s']:.0f} |"
        for r in rows
    ]
    return head + "\n".join(lines) + "\n"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--source", choices=["sim", "synth"], default="sim")
    parser.add_argument("--seconds", type=float, default=7.3, help="sim: sequence length")
    parser.add_argument("--scans", type=int, default=40, help="synth: scans")
    parser.add_argument("--imu", type=int, default=24000, help="synth: IMU messages")
    parser.add_argument("--repeat", type=int, default=3, help="best of N timed reads")
    parser.add_argument("--formats", nargs="+", default=["ros1", "mcap", "sqlite"])
    parser.add_argument("--write-docs", action="store_true")
    args = parser.parse_args()
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp)
        if args.source == "sim":
            sim_s = simulate(out, args.formats, args.seconds)
            print(f"simulated and wrote all formats in {sim_s:.1f} s")
        for fmt in args.formats:
            write_s = (
                write_synth(out / NAMES[fmt], fmt, args.scans, args.imu)
                if args.source == "synth"
                else None
            )
            rows.append(measure(out / NAMES[fmt], fmt, args.repeat))
            if write_s is not None:
                rows[-1]["write"] = f"{rows[-1]['MB'] / write_s:.0f}"
            print(rows[-1], flush=True)
    text = table(rows, args.source, args.repeat)
    print(text)
    if args.write_docs:
        doc = DOCS.read_text()
        block = f"{START}\n{text}{END}"
        DOCS.write_text(re.sub(re.escape(START) + ".*?" + re.escape(END), block, doc, flags=re.S))


if __name__ == "__main__":
    main()
