"""Recovery benchmark: a kill -9 of each service process, and how long until its run is
computing again, with every run finished exactly once.

    .venv/bin/python benchmarks/bench_recovery.py [--repeats 3] [--runs 4]

Scenarios, each on a fresh data directory with SQLite, the default heartbeat, lease and reaper
settings, and the paced stand-in engine of the tests (so the numbers are the service's, not
the engine's):

- ``worker``: ``paloc serve`` with its embedded worker; the worker is killed mid-run.
- ``api``: the ``paloc serve`` process itself is killed mid-run and started again at once (as
  systemd or compose would); its worker dies with it.
- ``compute``: the compute process of the running attempt is killed.
- ``standalone worker``: ``paloc serve --workers 0`` with two ``paloc worker`` processes; the
  one computing is killed, and only the lease expiry tells the others (no supervisor knows).

The kill lands while the last queued run is computing (so its retry waits behind no other
run). Times are from the kill: until that run is computing again in a new attempt
(recovery), until it has finished, and until every queued run has. Exactly once: every
run succeeded with one succeeded attempt whose artifacts are all it has, and the stand-in
engine's journal has one finished computation per run (an interrupted one never completes).
Prints a Markdown table for docs/deployment.md.
"""

from __future__ import annotations

import argparse
import os
import platform
import signal
import statistics
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))
from helpers.service import (  # noqa: E402
    PALOC,
    Proc,
    Service,
    free_port,
    service_env,
    wait_for,
    write_small_bag,
    write_small_map,
)
from paloc_server.client import Client  # noqa: E402

FRAMES, FRAME_S = 50, 0.1  # 5 s of paced computing per run
KILL_AT_FRAME = 3  # progress lags by up to a heartbeat (2 s): the kill lands mid-computation
SCENARIOS = ("worker", "api", "compute", "standalone worker")


def children(pid: int) -> list[int]:
    found: list[int] = []
    for task in Path(f"/proc/{pid}/task").iterdir():
        found += [int(p) for p in (task / "children").read_text().split()]
    return found


@dataclass
class Deployment:
    root: Path
    standalone: bool
    port: int = field(default_factory=free_port)
    serve: Proc | None = None
    workers: list[Proc] = field(default_factory=list)

    def __post_init__(self) -> None:
        self.root.mkdir(parents=True, exist_ok=True)
        self.env = service_env(
            self.root / "data",
            PALOC_HEARTBEAT_SECONDS="2",
            PALOC_STALE_AFTER_SECONDS="30",
            PALOC_REAPER_SECONDS="5",
            PALOC_ENGINE="helpers.service:paced_engine",
            PALOC_TEST_JOURNAL=str(self.root / "journal"),
            PALOC_TEST_FRAMES=str(FRAMES),
            PALOC_TEST_FRAME_S=str(FRAME_S),
        )
        self.url = f"http://127.0.0.1:{self.port}"

    def start_serve(self) -> None:
        args = [*PALOC, "serve", "--port", str(self.port), "--data-dir", str(self.root / "data")]
        if self.standalone:
            args += ["--workers", "0"]
        self.serve = Proc(args, self.env, self.root / "serve.log")
        wait_for(self.answers, 60, what="paloc serve")

    def answers(self) -> bool:
        import httpx

        try:
            return httpx.get(f"{self.url}/healthz", timeout=2).status_code == 200
        except httpx.TransportError:
            return False

    def start_workers(self, count: int) -> None:
        for i in range(count):
            self.workers.append(Proc([*PALOC, "worker"], self.env, self.root / f"w{i}.log"))

    def stop(self) -> None:
        for proc in [*self.workers, *([self.serve] if self.serve else [])]:
            proc.stop()

    def finishes(self) -> int:
        journal = self.root / "journal"
        return journal.read_text().count("finish") if journal.exists() else 0


def kill_victim(scenario: str, deployment: Deployment, running: dict) -> None:
    assert deployment.serve is not None
    if scenario == "worker":
        os.kill(children(deployment.serve.pid)[0], signal.SIGKILL)
    elif scenario == "api":
        deployment.serve.kill9()
    elif scenario == "compute":
        os.kill(running["worker_pid"], signal.SIGKILL)
    else:
        victim = next(w for w in deployment.workers if running["worker"].endswith(f":{w.pid}"))
        victim.kill9()


def one_trial(scenario: str, root: Path, runs: int) -> dict[str, float]:
    deployment = Deployment(root, standalone=scenario == "standalone worker")
    try:
        deployment.start_serve()
        if deployment.standalone:
            deployment.start_workers(2)
        token = Service(root, deployment.env).create_user("bench", "admin")
        client = Client(deployment.url, token)
        seq = client.upload(write_small_bag(root / "s.bag"), "sequence")["resource_id"]
        pmap = client.upload(write_small_map(root / "m.pcd"), "map")["resource_id"]
        ids = [client.create_run(seq, pmap)["id"] for _ in range(runs)]
        target = ids[-1]  # the last: its retry waits for no other run
        running = wait_for(
            lambda: (
                (r := client.run(target))["state"] == "running"
                and (r["progress"].get("frames_done") or 0) >= KILL_AT_FRAME
                and r
            ),
            120,
            interval=0.05,
            what="the last run to be computing",
        )
        killed = time.monotonic()
        kill_victim(scenario, deployment, running)
        if scenario == "api":
            deployment.start_serve()

        def computing_again() -> bool:
            """The interrupted run computing in a new attempt (or already done)."""
            try:
                run = client.run(target)
            except Exception:  # the API may be restarting
                return False
            return run["attempt"] > running["attempt"] and (
                run["state"] == "succeeded"
                or (run["state"] == "running" and bool(run["progress"].get("frames_done")))
            )

        wait_for(computing_again, 300, interval=0.05, what="the run to compute again")
        recovered = time.monotonic() - killed
        interrupted = client.wait(target, poll_s=0.1, timeout_s=600)
        interrupted_s = time.monotonic() - killed
        finals = [client.wait(i, poll_s=0.2, timeout_s=600) for i in ids]
        drained = time.monotonic() - killed
        once = (
            all(r["state"] == "succeeded" for r in finals)
            and all([a["outcome"] for a in r["attempts"]].count("succeeded") == 1 for r in finals)
            and all(len({a["attempt"] for a in r["artifacts"]}) == 1 for r in finals)
            and deployment.finishes() == runs  # no computation ran to its end twice
        )
        if not once:
            details = [(r["id"], r["state"], r["attempt"], r["error"]) for r in finals]
            journal = (root / "journal").read_text().split()
            print(f"{scenario}: {details}, journal {journal}", file=sys.stderr)
        return {
            "recovery_s": recovered,
            "interrupted_s": interrupted_s,
            "drained_s": drained,
            "once": float(once),
            "attempts": interrupted["attempt"],
        }
    finally:
        deployment.stop()


def machine() -> str:
    cpu = next(
        (
            line.split(":", 1)[1].strip()
            for line in Path("/proc/cpuinfo").read_text().splitlines()
            if line.startswith("model name")
        ),
        platform.processor(),
    )
    return f"{os.cpu_count()} cores, {cpu}, Python {platform.python_version()}"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--runs", type=int, default=4, help="runs queued per trial")
    parser.add_argument("--scenarios", nargs="*", default=list(SCENARIOS))
    args = parser.parse_args()
    load_before = subprocess.run(["uptime"], capture_output=True, text=True).stdout.strip()
    rows = []
    with tempfile.TemporaryDirectory(prefix="paloc-recovery-") as tmp:
        for scenario in args.scenarios:
            trials = [
                one_trial(scenario, Path(tmp) / f"{scenario.replace(' ', '-')}-{i}", args.runs)
                for i in range(args.repeats)
            ]
            rec = [t["recovery_s"] for t in trials]
            rows.append(
                f"| {scenario} | {statistics.median(rec):.1f} s (max {max(rec):.1f} s) | "
                f"{statistics.median(t['interrupted_s'] for t in trials):.1f} s | "
                f"{statistics.median(t['drained_s'] for t in trials):.1f} s | "
                f"{sum(int(t['once']) for t in trials)}/{len(trials)} |"
            )
            print(rows[-1], file=sys.stderr, flush=True)
    load_after = subprocess.run(["uptime"], capture_output=True, text=True).stdout.strip()
    print(
        f"{time.strftime('%Y-%m-%d')}, {machine()}; {args.runs} runs of {FRAMES * FRAME_S:.0f} s "
        f"queued per trial, {args.repeats} trials per kill."
    )
    print(f"Load (`uptime`) before: `{load_before}`; after: `{load_after}`.\n")
    print(
        "| kill -9 of | computing again (recovery), median | interrupted run finished, "
        "median | all runs finished, median | every run finished exactly once |"
    )
    print("| --- | --- | --- | --- | --- |")
    print("\n".join(rows))


if __name__ == "__main__":
    main()
