"""The deployment topology as processes on this machine (issue 7's acceptance test):
``paloc serve`` + 3 ``paloc worker`` processes + PostgreSQL (a fresh database) + Redis (a fresh
queue) + one shared storage directory. Six runs, one worker SIGKILLed mid-run: every run
succeeds exactly once, no run is ever computed by two workers at the same time, and every
output is in the shared storage with the sha256 the API reports. A second test runs the real
engine on a small simulated sequence through the same topology.
"""

from __future__ import annotations

import hashlib
import os
import subprocess
import time
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

import pytest

from helpers.deploy import simulate_mcr, topology
from helpers.service import PALOC, REPO, alive, journal, wait_for, write_small_bag, write_small_map
from paloc_server.client import Client, sidecar_overrides

pytestmark = [pytest.mark.postgres, pytest.mark.redis, pytest.mark.slow]
FRAMES = 30
RUNS = 6
WORKERS = 3


def utc(text: str) -> datetime:
    """An API timestamp (UTC, naive on some backends) as an aware datetime."""
    value = datetime.fromisoformat(text)
    return value if value.tzinfo else value.replace(tzinfo=UTC)


def interval(attempt: dict[str, Any]) -> tuple[datetime, datetime]:
    return utc(attempt["started_at"]), utc(attempt["finished_at"])


def overlaps(a: tuple[datetime, datetime], b: tuple[datetime, datetime]) -> bool:
    return a[0] < b[1] and b[0] < a[1]


def poses(path: Path) -> int:
    """Pose lines of a TUM file (comment lines start with #)."""
    return sum(1 for line in path.read_text().splitlines() if line and not line.startswith("#"))


def assert_stored(topo, client: Client, run: dict[str, Any], kind: str, target: Path) -> Path:  # type: ignore[no-untyped-def]
    """The artifact downloads with the sha256 the API lists, and that blob is in the shared
    storage root (content-addressed) with the same bytes."""
    artifact = next(a for a in run["artifacts"] if a["kind"] == kind)
    client.download(run["id"], kind, target)
    digest = hashlib.sha256(target.read_bytes()).hexdigest()
    assert digest == artifact["sha256"]
    blobs = list((topo.storage / "blobs" / digest[:2]).glob(f"{digest}*"))
    assert len(blobs) == 1, blobs
    assert blobs[0].read_bytes() == target.read_bytes()
    return target


def test_six_runs_three_workers_one_sigkilled(tmp_path: Path) -> None:
    started = time.monotonic()
    with topology(
        tmp_path,
        WORKERS,
        PALOC_ENGINE="helpers.service:paced_engine",
        PALOC_TEST_JOURNAL=str(tmp_path / "journal"),
        PALOC_TEST_FRAMES=str(FRAMES),
        PALOC_TEST_FRAME_S="0.1",
    ) as (topo, token):
        client = Client(topo.url, token)
        seq = client.upload(write_small_bag(tmp_path / "s.bag"), "sequence")["resource_id"]
        pmap = client.upload(write_small_map(tmp_path / "m.pcd"), "map")["resource_id"]
        ids = [client.create_run(seq, pmap)["id"] for _ in range(RUNS)]

        def computing() -> dict[str, Any] | None:
            for run in client.get("/runs", params={"state": "running"}):
                if (run["progress"].get("frames_done") or 0) >= 5:
                    return run
            return None

        victim_run = wait_for(computing, 60, what="a run to be computing")
        victim = next(w for w in topo.workers if victim_run["worker"].endswith(f":{w.pid}"))
        compute_pid = victim_run["worker_pid"]
        victim.kill9()
        wait_for(
            lambda: not alive(compute_pid),
            5,
            interval=0.02,
            what="the killed worker's compute process to die with it",
        )
        compute_died = datetime.now(UTC)

        runs = {i: client.wait(i, poll_s=0.3, timeout_s=80) for i in ids}

        assert {r["state"] for r in runs.values()} == {"succeeded"}, runs
        for run_id, run in runs.items():
            outcomes = [a["outcome"] for a in run["attempts"]]
            expected = ["lost", "succeeded"] if run_id == victim_run["id"] else ["succeeded"]
            assert outcomes == expected, (run_id, run["attempts"])
            final = run["attempts"][-1]
            assert {a["attempt"] for a in run["artifacts"]} == {final["attempt"]}
            # no run computed by two workers at once: its attempts follow one another
            for earlier, later in zip(run["attempts"], run["attempts"][1:], strict=False):
                assert interval(earlier)[1] <= interval(later)[0]
            trajectory = assert_stored(
                topo, client, run, "trajectory_tum", tmp_path / f"traj{run_id}.tum"
            )
            assert poses(trajectory) == FRAMES
        lost = runs[victim_run["id"]]["attempts"][0]
        assert lost["worker"].endswith(f":{victim.pid}")
        # the killed computation was gone before anyone else started this run
        assert compute_died <= interval(runs[victim_run["id"]]["attempts"][1])[0]

        # each worker process computed one run at a time, and the workers ran in parallel
        succeeded = [a for r in runs.values() for a in r["attempts"] if a["outcome"] == "succeeded"]
        by_worker: dict[str, list[tuple[datetime, datetime]]] = {}
        for attempt in succeeded:
            by_worker.setdefault(attempt["worker"], []).append(interval(attempt))
        for spans in by_worker.values():
            assert not any(overlaps(a, b) for i, a in enumerate(spans) for b in spans[i + 1 :])
        assert len(by_worker) >= 2, by_worker
        assert any(
            overlaps(interval(a), interval(b))
            for a in succeeded
            for b in succeeded
            if a["worker"] != b["worker"]
        )

        entries = journal(topo.service)
        assert sum(e.startswith("finish") for e in entries) == RUNS, entries
        assert sum(e.startswith("start") for e in entries) == RUNS + 1, entries
    assert time.monotonic() - started < 90


def test_real_engine_through_the_topology(tmp_path: Path) -> None:
    """``paloc submit --wait`` against the topology, the real engine on an 8 s simulated
    VLP-16 sequence: one pose per scan, centimetre-accurate against the exact ground truth."""
    sim = simulate_mcr(tmp_path / "mcr", 8, "--map-resolution", "0.05", timeout=120)
    with topology(
        tmp_path / "topo", 2, PALOC_HEARTBEAT_SECONDS="1", PALOC_STALE_AFTER_SECONDS="30"
    ) as (topo, token):
        assert sidecar_overrides(sim / "sequence.bag")  # the extrinsic travels with the run
        submit = subprocess.run(
            [
                *PALOC,
                "submit",
                str(sim / "sequence.bag"),
                "--map",
                str(sim / "map.pcd"),
                "--server",
                topo.url,
                "--token",
                token,
                "--preset",
                "vlp16",
                "--wait",
                "--out",
                str(tmp_path / "gt"),
                "--timeout",
                "120",
            ],
            capture_output=True,
            text=True,
            timeout=180,
            cwd=REPO,
            env={**os.environ, "PALOC_SERVER": "", "PALOC_TOKEN": ""},
        )
        assert submit.returncode == 0, submit.stderr
        client = Client(topo.url, token)
        (run,) = client.get("/runs")
        run = client.run(run["id"])
        assert run["state"] == "succeeded" and [a["outcome"] for a in run["attempts"]] == [
            "succeeded"
        ]
        trajectory = assert_stored(topo, client, run, "trajectory_tum", tmp_path / "traj.tum")
        assert poses(trajectory) == poses(sim / "gt_scans.tum") == 80
        # scored by the service itself: the exact ground truth against the run, no alignment
        score = subprocess.run(
            [
                *PALOC,
                "score",
                str(sim / "gt_scans.tum"),
                "--run",
                str(run["id"]),
                "--server",
                topo.url,
                "--token",
                token,
                "--align",
                "none",
                "--max-ate",
                "0.05",
                "--json",
            ],
            capture_output=True,
            text=True,
            timeout=120,
            cwd=REPO,
        )
        assert score.returncode == 0, score.stdout + score.stderr
