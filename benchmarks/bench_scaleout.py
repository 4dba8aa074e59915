"""Scale-out benchmark: runs per hour with 1, 2 and 3 workers on this machine.

    .venv/bin/python benchmarks/bench_scaleout.py [--workers 1 2 3] [--runs 6] [--seconds 8]

The deployment topology as processes (tests/helpers/deploy.py): ``paloc serve --workers
0``, N ``paloc worker`` processes, a fresh PostgreSQL database and Redis queue per N, one shared
storage directory. Each N gets the same batch of real-engine runs on one small simulated
sequence (mcr, handheld, VLP-16); throughput is the batch over its makespan (first run created
to last run finished). Prints a Markdown table for docs/deployment.md.
"""

from __future__ import annotations

import argparse
import os
import statistics
import sys
import tempfile
import time
from datetime import UTC, datetime
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))
from helpers.deploy import simulate_mcr, topology  # noqa: E402
from paloc_server.client import Client, sidecar_overrides  # noqa: E402


def utc(text: str) -> datetime:
    value = datetime.fromisoformat(text)
    return value if value.tzinfo else value.replace(tzinfo=UTC)


def busy_cpu_s() -> float:
    """CPU seconds the whole machine spent busy (all processes, all cores), from /proc/stat."""
    fields = [int(v) for v in Path("/proc/stat").read_text().split("\n")[0].split()[1:]]
    idle = fields[3] + fields[4]  # idle + iowait
    return (sum(fields[:8]) - idle) / os.sysconf("SC_CLK_TCK")


def own_cpu_s() -> float:
    """CPU seconds of this process and every descendant already waited for (API, workers
    and, through the workers, their compute processes)."""
    times = os.times()
    return times.user + times.system + times.children_user + times.children_system


def simulate(out: Path, seconds: float) -> Path:
    return out if (out / "sequence.bag").exists() else simulate_mcr(out, seconds)


def measure(root: Path, sim: Path, workers: int, runs: int) -> dict[str, float]:
    """Makespan and per-run compute time of ``runs`` runs on ``workers`` workers, and how
    many cores other jobs on the machine used meanwhile (the machine is shared)."""
    wall0, busy0, own0 = time.monotonic(), busy_cpu_s(), own_cpu_s()
    with topology(root, workers, PALOC_HEARTBEAT_SECONDS="1", PALOC_STALE_AFTER_SECONDS="120") as (
        topo,
        token,
    ):
        client = Client(topo.url, token)
        seq = client.upload(sim / "sequence.bag", "sequence")["resource_id"]
        pmap = client.upload(sim / "map.pcd", "map")["resource_id"]
        time.sleep(3)  # workers connected and idle before the batch arrives
        load = os.getloadavg()[0]
        ids = [
            client.create_run(
                seq, pmap, preset="vlp16", overrides=sidecar_overrides(sim / "sequence.bag")
            )["id"]
            for _ in range(runs)
        ]
        done = [client.wait(i, poll_s=0.5, timeout_s=3600) for i in ids]
        load_end = os.getloadavg()[0]
    wall = time.monotonic() - wall0
    others = max(0.0, (busy_cpu_s() - busy0) - (own_cpu_s() - own0)) / wall
    failed = [d["id"] for d in done if d["state"] != "succeeded"]
    if failed:
        raise RuntimeError(f"runs {failed} did not succeed")
    attempts = [a for d in done for a in d["attempts"] if a["outcome"] == "succeeded"]
    if len(attempts) != runs or any(len(d["attempts"]) != 1 for d in done):
        raise RuntimeError("a run was computed more than once")
    first = min(utc(d["created_at"]) for d in done)
    last = max(utc(d["finished_at"]) for d in done)
    makespan = (last - first).total_seconds()
    compute = [(utc(a["finished_at"]) - utc(a["started_at"])).total_seconds() for a in attempts]
    return {
        "workers": workers,
        "runs": runs,
        "makespan_s": makespan,
        "runs_per_hour": runs / makespan * 3600,
        "run_s": statistics.mean(compute),
        "distinct_workers": len({a["worker"] for a in attempts}),
        "load": load,
        "load_end": load_end,
        "others": others,
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--workers", type=int, nargs="+", default=[1, 2, 3])
    parser.add_argument("--runs", type=int, default=6)
    parser.add_argument("--seconds", type=float, default=8.0, help="simulated sequence length")
    parser.add_argument("--sequence-dir", type=Path, help="reuse a simulated sequence")
    args = parser.parse_args()
    with tempfile.TemporaryDirectory(prefix="bench_scaleout_") as tmp:
        root = Path(tmp)
        sim = simulate(args.sequence_dir or root / "sim", args.seconds)
        frames = sum(
            1
            for line in (sim / "gt_scans.tum").read_text().splitlines()
            if line and not line.startswith("#")
        )
        print(
            f"cores: {os.cpu_count()}, sequence: mcr/handheld/vlp16 {args.seconds:g} s "
            f"({frames} frames), {args.runs} runs per row, "
            f"load average before: {os.getloadavg()[0]:.2f}",
            flush=True,
        )
        rows = [measure(root / f"w{n}", sim, n, args.runs) for n in args.workers]
    base = rows[0]["runs_per_hour"]
    print(
        "\n| workers | runs | makespan | runs/hour | speed-up | mean run (compute) "
        "| workers used | load avg (1 min) start / end | cores used by other jobs |"
    )
    print("| --- | --- | --- | --- | --- | --- | --- | --- | --- |")
    for r in rows:
        print(
            f"| {r['workers']} | {r['runs']} | {r['makespan_s']:.1f} s | "
            f"{r['runs_per_hour']:.0f} | {r['runs_per_hour'] / base:.2f}x | "
            f"{r['run_s']:.1f} s | {r['distinct_workers']} | "
            f"{r['load']:.2f} / {r['load_end']:.2f} | {r['others']:.2f} |"
        )


if __name__ == "__main__":
    main()
