"""Decoding throughput of SequenceReader for a 128-beam Ouster-like bag in each format.

Synthesises ``--scans`` sweeps of 128 x 1024 points (ouster layout, 48 B/point, ~6.3 MB per
message) plus 200 Hz IMU with ``BagWriter``, then times, per format:
raw iteration (bag library only), ``scans()`` (deserialize + ``decode_pointcloud2``) and
``imu()`` (``--imu`` messages), and measures the peak traced memory of ``scans()``.
``--write-docs`` replaces the results section of docs/readers.md.

    .venv/bin/python benchmarks/bench_decode.py --scans 40 --imu 24000 --write-docs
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


def synth_sweep(index: int, rng: np.random.Generator) -> np.ndarray:
    """An organized 128 x 1024 sweep of a room-sized scene with 3 % non-returns."""
    az = np.pi - 2 * np.pi * np.arange(COLS) / COLS
    el = np.deg2rad(np.linspace(22.5, -22.5, ROWS))[:, None]
    r = rng.uniform(1.0, 40.0, (ROWS, COLS))
    xyz = np.stack([r * np.cos(el) * np.cos(az), r * np.cos(el) * np.sin(az), r * np.sin(el)], -1)
    xyz[rng.random((ROWS, COLS)) < 0.03] = np.nan
    t_col = np.arange(COLS) / COLS * PERIOD
    return pack_points("ouster", xyz, t_col, T0_NS * 1e-9 + index * PERIOD, intensity=r)


def write_bag(path: Path, fmt: str, scans: int, n_imu: int) -> None:
    rng = np.random.default_rng(0)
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


def best_of(repeat: int, func: Callable[[], Any]) -> tuple[float, Any]:
    """Shortest wall time of ``repeat`` runs (the machine is shared) and the last result."""
    times, result = [], None
    for _ in range(repeat):
        t = time.perf_counter()
        result = func()
        times.append(time.perf_counter() - t)
    return min(times), result


def measure(path: Path, fmt: str, scans: int, n_imu: int, repeat: int) -> dict:
    t = time.perf_counter()
    write_bag(path, fmt, scans, n_imu)
    write_s = time.perf_counter() - t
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
        "MB": nbytes / 1e6,
        "write_MBps": nbytes / 1e6 / write_s,
        "raw_MBps": nbytes / 1e6 / raw_s,
        "decode_MBps": nbytes / 1e6 / scan_s,
        "scans_per_s": scans / scan_s,
        "Mpts_per_s": points / 1e6 / scan_s,
        "peak_MB": peak / 1e6,
        "imu_per_s": len(imu) / imu_s,
    }


def table(rows: list[dict], scans: int, n_imu: int, repeat: int) -> str:
    head = (
        f"{scans} scans of {ROWS} x {COLS} points (ouster layout, 48 B/point, "
        f"{rows[0]['MB'] / scans:.1f} MB/scan), {n_imu} IMU messages; Python "
        f"{platform.python_version()}, {platform.machine()}, 1 process, bag in the page cache "
        f"(written just before), reads best of {repeat} on a shared 2-core machine.\n\n"
        "| format | PointCloud2 MB | write MB/s | raw read MB/s | decode MB/s | scans/s "
        "| Mpoints/s | peak MB (scans) | IMU msgs/s |\n|---|---|---|---|---|---|---|---|---|\n"
    )
    lines = [
        f"| {r['format']} | {r['MB']:.0f} | {r['write_MBps']:.0f} | {r['raw_MBps']:.0f} "
        f"| {r['decode_MBps']:.0f} | {r['scans_per_s']:.1f} | {r['Mpts_per_s']:.1f} "
        f"| {r['peak_MB']:.0f} | {r['imu_per_s']:.0f} |"
        for r in rows
    ]
    return head + "\n".join(lines) + "\n"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scans", type=int, default=40)
    parser.add_argument("--imu", type=int, default=24000, help="IMU messages (200 Hz)")
    parser.add_argument("--repeat", type=int, default=3, help="best of N timed reads")
    parser.add_argument("--formats", nargs="+", default=["ros1", "mcap", "sqlite"])
    parser.add_argument("--write-docs", action="store_true")
    args = parser.parse_args()
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for fmt in args.formats:
            path = Path(tmp) / ("bench.bag" if fmt == "ros1" else f"bench_{fmt}")
            rows.append(measure(path, fmt, args.scans, args.imu, args.repeat))
            print(rows[-1], flush=True)
    text = table(rows, args.scans, args.imu, args.repeat)
    print(text)
    if args.write_docs:
        doc = DOCS.read_text()
        block = f"{START}\n{text}{END}"
        DOCS.write_text(re.sub(re.escape(START) + ".*?" + re.escape(END), block, doc, flags=re.S))


if __name__ == "__main__":
    main()
