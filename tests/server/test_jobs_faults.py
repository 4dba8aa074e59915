"""Job runner under faults, with real API and worker processes and a paced stand-in engine:
a worker killed with SIGKILL mid-run, cancel of a running run, crashes and bounded retries,
input errors, two workers competing for the same runs, and a run over its wall-time limit."""

from __future__ import annotations

import subprocess
import sys
import time
from pathlib import Path

import pytest

from helpers.service import (
    PALOC,
    alive,
    journal,
    start_service,
    stop_service,
    wait_for,
    write_small_bag,
    write_small_map,
)
from paloc_server.client import Client

BACKENDS = [
    pytest.param("sqlite", id="sqlite"),
    pytest.param("postgres", id="postgres-redis", marks=[pytest.mark.postgres, pytest.mark.redis]),
]


@pytest.fixture
def make(tmp_path: Path):  # type: ignore[no-untyped-def]
    started = []

    def factory(backend: str, frames: int, frame_s: float = 0.1, **extra: str):  # type: ignore[no-untyped-def]
        service, token = start_service(
            tmp_path / f"svc{len(started)}",
            backend,
            PALOC_ENGINE="helpers.service:paced_engine",
            PALOC_TEST_JOURNAL=str(tmp_path / f"journal{len(started)}"),
            PALOC_TEST_FRAMES=str(frames),
            PALOC_TEST_FRAME_S=str(frame_s),
            **extra,
        )
        started.append(service)
        client = Client(service.url, token)
        seq = client.upload(
            write_small_bag(tmp_path / "s.bag")
            if not (tmp_path / "s.bag").exists()
            else tmp_path / "s.bag",
            "sequence",
        )
        pmap = client.upload(
            write_small_map(tmp_path / "m.pcd")
            if not (tmp_path / "m.pcd").exists()
            else tmp_path / "m.pcd",
            "map",
        )
        return service, client, seq["resource_id"], pmap["resource_id"]

    yield factory
    for service in started:
        stop_service(service)


@pytest.mark.parametrize("backend", BACKENDS)
def test_killed_worker_run_is_requeued_and_succeeds_once(make, backend: str) -> None:
    service, client, seq, pmap = make(backend, frames=40)
    workers = [service.start_worker(), service.start_worker()]
    run = client.create_run(seq, pmap)
    running = wait_for(
        lambda: (
            (r := client.run(run["id"]))["state"] == "running"
            and (r["progress"].get("frames_done") or 0) >= 3
            and r
        ),
        60,
        what="the run to be computing",
    )
    victim = next(w for w in workers if running["worker"].endswith(f":{w.pid}"))
    compute_pid = running["worker_pid"]
    victim.kill9()
    wait_for(lambda: not alive(compute_pid), 5, what="the orphaned compute process to die")
    done = client.wait(run["id"], poll_s=0.3, timeout_s=90)
    assert done["state"] == "succeeded", done
    assert done["attempt"] == 2
    assert [a["outcome"] for a in done["attempts"]] == ["lost", "succeeded"]
    assert {a["attempt"] for a in done["artifacts"]} == {2}
    entries = journal(service)
    assert sum(e.startswith("finish") for e in entries) == 1, entries
    assert sum(e.startswith("start") for e in entries) == 2, entries
    trajectory = service.root / "traj.tum"
    client.download(run["id"], "trajectory_tum", trajectory)
    assert len(trajectory.read_text().splitlines()) == 40


@pytest.mark.parametrize("backend", BACKENDS)
def test_cancel_kills_the_compute_process(make, backend: str) -> None:
    service, client, seq, pmap = make(backend, frames=600)
    service.start_worker()
    run = client.create_run(seq, pmap)
    running = wait_for(
        lambda: (r := client.run(run["id"]))["progress"].get("frames_done") and r,
        60,
        what="the run to be computing",
    )
    pid = running["worker_pid"]
    assert alive(pid)
    assert client.cancel(run["id"])["cancel_requested"] is True
    # the bound only stops a hang (it takes well under a second); that the run was cut short
    # shows in its state and in the missing artifacts
    wait_for(lambda: not alive(pid), 60, interval=0.05, what="the compute process to exit")
    final = client.wait(run["id"], poll_s=0.2, timeout_s=10)
    assert final["state"] == "cancelled"
    assert final["artifacts"] == []
    assert not any(e.startswith("finish") for e in journal(service))


def test_cancel_queued_run_never_starts(make) -> None:
    service, client, seq, pmap = make("sqlite", frames=5)
    run = client.create_run(seq, pmap)  # no worker yet
    assert client.cancel(run["id"])["state"] == "cancelled"
    service.start_worker()
    second = client.create_run(seq, pmap)
    assert client.wait(second["id"], poll_s=0.2, timeout_s=60)["state"] == "succeeded"
    assert client.run(run["id"])["state"] == "cancelled"
    assert client.run(run["id"])["attempt"] == 0


def test_crash_is_retried_then_succeeds(make) -> None:
    service, client, seq, pmap = make("sqlite", frames=5, PALOC_TEST_CRASHES="1")
    service.start_worker()
    run = client.wait(client.create_run(seq, pmap)["id"], poll_s=0.2, timeout_s=60)
    assert run["state"] == "succeeded"
    assert [a["outcome"] for a in run["attempts"]] == ["failed", "succeeded"]
    assert "exited with 3" in run["attempts"][0]["error"]


def test_retries_are_bounded(make) -> None:
    service, client, seq, pmap = make(
        "sqlite", frames=5, PALOC_TEST_CRASHES="99", PALOC_MAX_ATTEMPTS="2"
    )
    service.start_worker()
    run = client.wait(client.create_run(seq, pmap)["id"], poll_s=0.2, timeout_s=60)
    assert run["state"] == "failed"
    assert run["attempt"] == 2 and len(run["attempts"]) == 2
    assert run["artifacts"] == []
    assert sum(e.startswith("start") for e in journal(service)) == 2


def test_input_error_fails_without_retry_and_submit_exits_1(make, tmp_path: Path) -> None:
    service, client, seq, pmap = make("sqlite", frames=5, PALOC_TEST_INPUT_ERROR="1")
    service.start_worker()
    submit = subprocess.run(
        [
            *PALOC,
            "submit",
            str(tmp_path / "s.bag"),
            "--map",
            str(tmp_path / "m.pcd"),
            "--server",
            service.url,
            "--token",
            client.http.headers["Authorization"][7:],
            "--wait",
            "--timeout",
            "60",
        ],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert submit.returncode == 1, submit.stderr
    assert "failed" in submit.stderr and "stand-in input error" in submit.stderr
    run = client.get("/runs")[0]
    assert run["state"] == "failed"
    assert run["attempt"] == 1
    assert run["error"] == "s.bag: stand-in input error"  # the user's file, not a server path
    logs = client.http.get(f"/api/v1/runs/{run['id']}/logs")
    assert logs.status_code == 200


@pytest.mark.parametrize("backend", BACKENDS)
def test_competing_workers_compute_each_run_once(make, backend: str) -> None:
    service, client, seq, pmap = make(backend, frames=3, frame_s=0.02)
    ids = [client.create_run(seq, pmap)["id"] for _ in range(6)]
    # each run gets a second queue message: claiming must still let only one compute it
    subprocess.run(
        [
            sys.executable,
            "-c",
            "import sys; from paloc_server.jobs.tasks import enqueue; "
            "[enqueue(int(i)) for i in sys.argv[1:]]",
            *map(str, ids),
        ],
        env=service.env,
        check=True,
        timeout=60,
    )
    service.start_worker()
    service.start_worker()
    for run_id in ids:
        assert client.wait(run_id, poll_s=0.3, timeout_s=120)["state"] == "succeeded"
    entries = journal(service)
    assert sum(e.startswith("finish") for e in entries) == len(ids)
    assert sum(e.startswith("start") for e in entries) == len(ids)
    comparison = client.get("/runs/compare", params={"ids": ids[:3]})
    assert [d["run_id"] for d in comparison["differences"]] == ids[1:3]
    assert all(d["ape_translation_rmse_m"] < 1e-9 for d in comparison["differences"])


def test_sigterm_hands_the_run_back_at_once(make) -> None:
    import signal

    service, client, seq, pmap = make("sqlite", frames=40, PALOC_STALE_AFTER_SECONDS="600")
    first = service.start_worker()
    run = client.create_run(seq, pmap)
    running = wait_for(
        lambda: (r := client.run(run["id"]))["progress"].get("frames_done") and r,
        60,
        what="the run to be computing",
    )
    first.popen.send_signal(signal.SIGTERM)  # immediate shutdown (SIGINT would drain)
    first.popen.wait(15)
    queued = wait_for(
        lambda: (r := client.run(run["id"]))["state"] == "queued" and r,
        10,
        what="the run to be handed back without waiting for the reaper",
    )
    assert queued["attempts"][0]["outcome"] == "lost"
    wait_for(lambda: not alive(running["worker_pid"]), 5, what="the compute process to die")
    service.start_worker()
    done = client.wait(run["id"], poll_s=0.3, timeout_s=90)
    assert done["state"] == "succeeded" and done["attempt"] == 2


def test_engine_error_fails_once_with_a_one_line_reason(make) -> None:
    service, client, seq, pmap = make("sqlite", frames=5, PALOC_TEST_ENGINE_BUG="1")
    service.start_worker()
    run = client.wait(client.create_run(seq, pmap)["id"], poll_s=0.2, timeout_s=60)
    assert run["state"] == "failed" and run["attempt"] == 1  # not retried: it would fail again
    assert run["error"].startswith("the engine failed on this input (IndexError: ")
    assert "\n" not in run["error"] and "Traceback" not in run["error"]
    assert "Traceback" in client.http.get(f"/api/v1/runs/{run['id']}/logs").text
    assert sum(e.startswith("start") for e in journal(service)) == 1


def test_run_over_its_time_limit_fails_naming_the_limit(make) -> None:
    from paloc_server.jobs.time_limit import format_seconds

    service, client, seq, pmap = make(
        "sqlite",
        frames=200,  # 20 s at 0.1 s a frame, far past the limit
        PALOC_RUN_TIME_LIMIT_FACTOR="4",
        PALOC_RUN_TIME_LIMIT_MIN_SECONDS="0.5",
    )
    duration = client.get(f"/sequences/{seq}")["info"]["duration"]
    service.start_worker()
    started = time.monotonic()
    run = client.wait(client.create_run(seq, pmap)["id"], poll_s=0.2, timeout_s=60)
    assert time.monotonic() - started < 15
    assert run["state"] == "failed" and run["attempt"] == 1  # not retried: it would time out again
    limit, length = format_seconds(4 * duration), format_seconds(duration)
    assert run["error"] == f"run exceeded its {limit} time limit (4 × the {length} sequence)"
    assert [a["outcome"] for a in run["attempts"]] == ["failed"]
    assert run["attempts"][0]["error"] == run["error"]
    assert not any(e.startswith("finish") for e in journal(service))
