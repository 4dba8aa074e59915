"""Decoding throughput of SequenceReader for a 128-beam Ouster bag in each format.

``--source sim`` (default): ``paloc.sim.simulate_sequence`` renders an OS1-128 x 1024 sequence
(ouster layout, 48 B/point, ~6.3 MB per message, 400 Hz IMU) of ``--seconds`` and writes it as
ROS1, MCAP and SQLite bags in one pass. ``--source synth``: ``--scans`` random organized sweeps
of the same layout and ``--imu`` samples, written with ``BagWriter`` (also times writing).
Then, per format: raw iteration (bag library only), ``scans()`` (deserialize +
``decode_pointcloud2``) and ``imu()``, best of ``--repeat``, and the peak traced memory of
``scans()``. ``--write-docs`` replaces the results section of docs/readers.md.

``--variants``: the same synthetic sweeps written as the recorders of other labs write them
(ROS1 lz4/bz2 chunks, ROS1 split, MCAP with per-message zstd, MCAP files of the ``mcap``
library with zstd/lz4 chunks, a ROS2 bag split over 3 files, Livox CustomMsg in ROS1) and
timed the same way; ``--write-docs`` then fills the variants section.

    .venv/bin/python benchmarks/bench_decode.py --seconds 7.3 --write-docs
    bench_decode.py --variants --scans 20 --imu 4000 --repeat 2 --write-docs
"""

from __future__ import annotations

import argparse
import platform
import re
import sys
import tempfile
import time
import tracemalloc
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))
from provenance import Provenance  # noqa: E402

from helpers.bag_variants import McapChunkWriter, join_split_ros2  # noqa: E402
from paloc.io.bag_reader import SequenceReader  # noqa: E402
from paloc.io.bag_writer import BagWriter  # noqa: E402
from paloc.sim.point_layouts import pack_points  # noqa: E402

ROWS, COLS, PERIOD, IMU_HZ = 128, 1024, 0.1, 200
T0_NS = 1_700_000_000_000_000_000
DOCS = Path(__file__).resolve().parents[1] / "docs" / "readers.md"
START, END = "<!-- bench:start -->", "<!-- bench:end -->"
VSTART, VEND = "<!-- bench-variants:start -->", "<!-- bench-variants:end -->"
LIVOX_POINTS = 24_000  # a Mid-360 / Avia message at 10 Hz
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


def _imu_arrays(n_imu: int, rng: np.random.Generator):
    stamps = T0_NS + np.arange(n_imu) * (1_000_000_000 // IMU_HZ)
    return stamps, rng.normal(0, 0.1, (n_imu, 3)) + [0, 0, 9.81], rng.normal(0, 0.01, (n_imu, 3))


def _bagwriter(fmt: str, compression: str | None):
    def write(path: Path, scans: int, n_imu: int, parts: int = 1) -> None:
        rng = np.random.default_rng(0)
        stamps, acc, gyr = _imu_arrays(n_imu, rng)
        bounds = np.linspace(0, scans, parts + 1).astype(int)
        paths = (
            [path] if parts == 1 else [path.parent / f"{path.name}_part{i}" for i in range(parts)]
        )
        if fmt == "ros1" and parts > 1:
            path.mkdir()
            paths = [path / f"rec_{i}.bag" for i in range(parts)]
        for part, target in enumerate(paths):
            lo, hi = bounds[part], bounds[part + 1]
            with BagWriter(target, fmt, compression=compression) as writer:
                for i in range(lo, hi):
                    writer.write_pointcloud2(
                        "/os/points", T0_NS + i * 100_000_000, "os_lidar", synth_sweep(i, rng)
                    )
                end = np.inf if part == parts - 1 else T0_NS + hi * 100_000_000
                sel = (stamps >= (T0_NS + lo * 100_000_000 if part else 0)) & (stamps < end)
                writer.write_imu_batch("/os/imu", stamps[sel], "os_imu", acc[sel], gyr[sel])
        if fmt != "ros1" and parts > 1:
            join_split_ros2(paths, path)

    return write


def _mcap_chunks(compression: str):
    def write(path: Path, scans: int, n_imu: int) -> None:
        rng = np.random.default_rng(0)
        stamps, acc, gyr = _imu_arrays(n_imu, rng)
        with (
            BagWriter(path.parent / "imu_template", "mcap", overwrite=True) as template,
            McapChunkWriter(path, compression) as writer,
        ):
            for i in range(scans):  # clouds through rosbags' CDR serializer, one message each
                cloud = synth_sweep(i, rng)
                writer.write_pointcloud2("/os/points", T0_NS + i * 100_000_000, "os_lidar", cloud)
            raw, (at, _, gyr_at, acc_at) = template._imu_template("os_imu", None, None)
            for k, stamp in enumerate(stamps.tolist()):
                buf = bytearray(raw)
                buf[at : at + 8] = np.array([stamp // 10**9, stamp % 10**9], "<u4").tobytes()
                buf[gyr_at : gyr_at + 24] = gyr[k].astype("<f8").tobytes()
                buf[acc_at : acc_at + 24] = acc[k].astype("<f8").tobytes()
                writer.write_raw("/os/imu", "sensor_msgs/msg/Imu", stamp, bytes(buf))

    return write


def _livox(path: Path, scans: int, n_imu: int) -> None:
    """livox_ros_driver/CustomMsg, as the driver records it (one object per point)."""
    rng = np.random.default_rng(0)
    stamps, acc, gyr = _imu_arrays(n_imu, rng)
    with BagWriter(path) as writer:
        types = writer.typestore.types
        point = types["livox_ros_driver/msg/CustomPoint"]
        for i in range(scans):
            stamp = T0_NS + i * 100_000_000
            xyz = rng.uniform(-40, 40, (LIVOX_POINTS, 3)).astype(np.float32).tolist()
            offs = np.sort(rng.integers(0, 100_000_000, LIVOX_POINTS)).tolist()
            pts = [
                point(offset_time=o, x=p[0], y=p[1], z=p[2], reflectivity=7, tag=16, line=k % 4)
                for k, (o, p) in enumerate(zip(offs, xyz, strict=True))
            ]
            msg = types["livox_ros_driver/msg/CustomMsg"](
                header=writer.header(stamp, "livox_frame", "/livox/lidar"),
                timebase=stamp,
                point_num=LIVOX_POINTS,
                lidar_id=0,
                rsvd=np.zeros(3, np.uint8),
                points=pts,
            )
            writer.write("/livox/lidar", "livox_ros_driver/msg/CustomMsg", stamp, msg)
        writer.write_imu_batch("/livox/imu", stamps, "livox_frame", acc / 9.80665, gyr)


#: name -> (writer(path, scans, n_imu), path name)
VARIANTS: dict[str, tuple[Callable[..., None], str]] = {
    "ros1 (plain)": (_bagwriter("ros1", None), "plain.bag"),
    "ros1 lz4 chunks": (_bagwriter("ros1", "lz4"), "lz4.bag"),
    "ros1 bz2 chunks": (_bagwriter("ros1", "bz2"), "bz2.bag"),
    "ros1 split, 3 files": (lambda p, s, n: _bagwriter("ros1", None)(p, s, n, 3), "split1"),
    "mcap, rosbags (plain)": (_bagwriter("mcap", None), "mcap_plain"),
    "mcap, zstd per message": (_bagwriter("mcap", "zstd"), "mcap_zstd"),
    "mcap file, zstd chunks": (_mcap_chunks("zstd"), "chunks_zstd.mcap"),
    "mcap file, lz4 chunks": (_mcap_chunks("lz4"), "chunks_lz4.mcap"),
    "ros2 mcap split, 3 files": (lambda p, s, n: _bagwriter("mcap", None)(p, s, n, 3), "split2"),
    "ros1 Livox CustomMsg": (_livox, "livox.bag"),
}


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


def variants_table(rows: list[dict], scans: int, n_imu: int, repeat: int) -> str:
    head = (
        f"synthetic random sweeps: {scans} scans of {ROWS} x {COLS} points (ouster layout, "
        f"48 B/point, 6.3 MB/scan; Livox: {LIVOX_POINTS} points, 19 B/point) and {n_imu} IMU "
        f"messages; best of {repeat} reads, bag in the page cache.\n\n"
        "| bag | files | compression | MB on disk | raw read MB/s | decode MB/s | scans/s "
        "| Mpoints/s | IMU msgs/s |\n|---|---|---|---|---|---|---|---|---|\n"
    )
    lines = [
        f"| {r['format']} | {r['files']} | {r['compression']} | {r['disk_MB']:.0f} "
        f"| {r['raw_MBps']:.0f} | {r['decode_MBps']:.0f} | {r['scans_per_s']:.1f} "
        f"| {r['Mpts_per_s']:.1f} | {r['imu_per_s']:.0f} |"
        for r in rows
    ]
    return head + "\n".join(lines) + "\n"


def run_variants(out: Path, scans: int, n_imu: int, repeat: int) -> list[dict]:
    rows = []
    for name, (write, fname) in VARIANTS.items():
        path = out / fname
        t = time.perf_counter()
        write(path, scans, n_imu)
        write_s = time.perf_counter() - t
        row = measure(path, name, repeat)
        with SequenceReader(path) as reader:
            storage = reader.info().storage
        row["files"] = len(storage["files"])
        row["compression"] = ", ".join(storage["compression"])
        files = [path] if path.is_file() else list(path.rglob("*"))
        row["disk_MB"] = sum(f.stat().st_size for f in files if f.is_file()) / 1e6
        row["write_s"] = write_s
        rows.append(row)
        print(row, flush=True)
    return rows


def _replace(doc: str, start: str, end: str, text: str) -> str:
    block = f"{start}\n{text}{end}"
    return re.sub(re.escape(start) + ".*?" + re.escape(end), lambda _: block, doc, flags=re.S)


def table(rows: list[dict], source: str, repeat: int, measured: Provenance) -> str:
    r0 = rows[0]
    what = "simulated OS1-128 (paloc.sim)" if source == "sim" else "synthetic random sweeps"
    head = (
        f"{measured.line()} {what}: {r0['scans']} scans of {ROWS} x {COLS} points "
        "(ouster layout, 48 B/point, "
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
    parser.add_argument("--variants", action="store_true", help="compressed/split/Livox bags")
    args = parser.parse_args()
    measured = Provenance()
    if args.variants:
        with tempfile.TemporaryDirectory() as tmp:
            rows = run_variants(Path(tmp), args.scans, args.imu, args.repeat)
        text = variants_table(rows, args.scans, args.imu, args.repeat)
        print(text)
        if args.write_docs:
            DOCS.write_text(_replace(DOCS.read_text(), VSTART, VEND, text))
        return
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
    text = table(rows, args.source, args.repeat, measured)
    print(text)
    if args.write_docs:
        DOCS.write_text(_replace(DOCS.read_text(), START, END, text))


if __name__ == "__main__":
    main()
