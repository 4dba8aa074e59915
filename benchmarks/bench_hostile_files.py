"""Time and peak memory of refusing each file of the hostile corpus (tests/helpers/hostile_files).

After importing every reader once, each file is refused in a forked child (so that one
file's allocations do not hide the next one's): the child times the library entry point of
the file's format and the parent reads the child's peak RSS from ``wait4``. The child's RSS
counts the pages it touches, its share of the imported libraries included (a fresh process
with the same imports has ~300 MiB resident). Prints a Markdown table, one row per format:
files, refused, max seconds and max peak RSS; then the slowest and the largest files.

    PYTHONPATH=worker:server .venv/bin/python benchmarks/bench_hostile_files.py

``--compare OLD_WORKER`` also runs the probe's LAS files and the compressed bombs in fresh
processes (2 GiB of address space beyond the imports, 30 s) with an older ``worker`` tree and
with this one, and prints their time, peak RSS (VmHWM, imports included) and outcome.
"""

from __future__ import annotations

import argparse
import collections
import contextlib
import json
import os
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))

from helpers.hostile_files import hostile_files, refuse  # noqa: E402


def _rss_kib() -> int:
    with open("/proc/self/status") as f:
        return int(f.read().split("VmRSS:")[1].split()[0])


def _refuse_in_child(case) -> tuple[float, str, int]:
    """(seconds, outcome, peak RSS KiB) of refusing ``case`` in a forked child."""
    read, write = os.pipe()
    pid = os.fork()
    if pid == 0:  # the child: refuse, report, exit without running any cleanup
        os.close(read)
        start = time.perf_counter()
        try:
            outcome = "refused: " + refuse(case)
        except BaseException as error:  # noqa: BLE001 - reported, not raised
            outcome = f"NOT REFUSED: {type(error).__name__}: {error}"
        seconds = time.perf_counter() - start
        os.write(write, json.dumps([seconds, outcome]).encode())
        os._exit(0)
    os.close(write)
    with os.fdopen(read) as f:
        seconds, outcome = json.loads(f.read() or '[0, "child died"]')
    _, _, usage = os.wait4(pid, 0)
    return seconds, outcome, usage.ru_maxrss


# files worth comparing with an older tree: the probe's LAS files and the bombs
COMPARED = (
    "las-header-only-vlrs.las",
    "las-points-4e9.las",
    "las-points-1e7.las",
    "las-points-1e8.las",
    "laz-points-1e8.laz",
    "pcd-compressed-lzf-bomb.pcd",
    "e57-record-count-9000.e57",
    "ros1-index-count-4e9.bag",
    "ros1-chunk-size-4e9.bag",
    "ros1-bz2-bomb.bag",
    "mcap-zstd-bomb.mcap",
    "mcap-lz4-bomb.mcap",
)
_FRESH = r"""
import pathlib, resource, sys, time
sys.path.insert(0, sys.argv[3])
import laspy, lazrs, open3d, pye57  # noqa: F401
from paloc.io import bag_reader, map_loader  # noqa: F401
from helpers.hostile_files import READERS
vm = int(open("/proc/self/status").read().split("VmSize:")[1].split()[0]) * 1024
resource.setrlimit(resource.RLIMIT_AS, (vm + 2 * 2**30,) * 2)
start = time.perf_counter()
try:
    READERS[sys.argv[2]](pathlib.Path(sys.argv[1]))
    out = "read (accepted)"
except BaseException as error:
    out = f"{type(error).__name__}: {str(error).splitlines()[0] if str(error) else ''}"
hwm = int(open("/proc/self/status").read().split("VmHWM:")[1].split()[0]) // 1024
print(f"{time.perf_counter() - start:.2f} | {hwm} | {out}")
"""


def compare(cases, trees: dict[str, str], seconds: float = 30.0) -> list[str]:
    """Each of ``COMPARED`` in a fresh process per source tree (``PYTHONPATH``), with the
    address space limited to 2 GiB beyond the imports: Markdown rows."""
    tests = str(Path(__file__).resolve().parents[1] / "tests")
    by_name = {c.path.name: c for c in cases}
    rows = ["| file | tree | s | peak RSS MiB | outcome |", "|---|---|---:|---:|---|"]
    for name in COMPARED:
        case = by_name[name]
        for label, tree in trees.items():
            env = {**os.environ, "PYTHONPATH": tree, "PYTHONDONTWRITEBYTECODE": "1"}
            try:
                run = subprocess.run(
                    [sys.executable, "-c", _FRESH, str(case.path), case.format, tests],
                    capture_output=True,
                    text=True,
                    timeout=seconds,
                    env=env,
                )
                line = (run.stdout.strip().splitlines() or ["- | - | crashed"])[-1]
            except subprocess.TimeoutExpired:
                line = f"> {seconds:.0f} | - | still running, killed"
            line = line.replace(str(case.path.parent) + "/", "")[:200]
            rows.append(f"| {name} | {label} | {line} |")
    return rows


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, help="also write the Markdown table here")
    parser.add_argument(
        "--compare",
        metavar="OLD_WORKER",
        help="also run a few files in fresh processes with this older `worker` tree (e.g. "
        "`git archive REV worker | tar -x -C /tmp/old`) and with this one",
    )
    args = parser.parse_args()

    import laspy  # noqa: F401 - every reader imported once, before the forks
    import open3d  # noqa: F401
    import pye57  # noqa: F401

    from paloc.io import bag_reader, map_loader, ouster_info, trajectory_io  # noqa: F401

    with tempfile.TemporaryDirectory() as tmp:
        cases = hostile_files(Path(tmp))
        for case in cases[:3]:  # warm the readers' lazy imports in the parent
            _ = _refuse_in_child(case)
            with contextlib.suppress(AssertionError):
                refuse(case)
        base = _rss_kib()
        rows = []
        for case in cases:
            seconds, outcome, peak = _refuse_in_child(case)
            rows.append((case, seconds, outcome, peak))
        compared = []
        if args.compare:
            here = str(Path(__file__).resolve().parents[1] / "worker")
            compared = compare(cases, {"before": args.compare, "now": here})
    by_format: dict[str, list] = collections.defaultdict(list)
    for row in rows:
        by_format[row[0].format].append(row)
    load = subprocess.run(["uptime"], capture_output=True, text=True).stdout.strip()
    lines = [
        f"{time.strftime('%Y-%m-%d %H:%M UTC', time.gmtime())}, {os.cpu_count()} cores; "
        f"uptime: {load}",
        "",
        f"{len(rows)} files; the parent's RSS after its imports: {base / 1024:.0f} MiB; the "
        "children's peak RSS (pages each touched, imported libraries included):",
        "",
        "| format | files | refused | max s | max peak RSS MiB |",
        "|---|---:|---:|---:|---:|",
    ]
    for fmt, group in by_format.items():
        refused = sum(r[2].startswith("refused") for r in group)
        lines.append(
            f"| {fmt} | {len(group)} | {refused} | {max(r[1] for r in group):.3f} | "
            f"{max(r[3] for r in group) / 1024:.0f} |"
        )
    slowest = max(rows, key=lambda r: r[1])
    largest = max(rows, key=lambda r: r[3])
    lines += [
        "",
        f"slowest: {slowest[0].id} ({slowest[1]:.3f} s); largest: {largest[0].id} "
        f"({largest[3] / 1024:.0f} MiB peak)",
    ]
    failed = [r for r in rows if not r[2].startswith("refused")]
    lines += [f"NOT REFUSED: {r[0].id}: {r[2]}" for r in failed]
    if compared:
        lines += ["", "Fresh processes, address space limited to 2 GiB beyond the imports:", ""]
        lines += compared
    text = "\n".join(lines)
    print(text)
    if args.out:
        args.out.write_text(text + "\n")
    own = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    print(f"(this process's own peak: {own / 1024:.0f} MiB)")
    sys.exit(1 if failed else 0)


if __name__ == "__main__":
    main()
