"""Workers as deployed (PostgreSQL + Redis, own data directory, shared storage): SIGTERM
(``docker stop``, scaling down) hands the run in progress back at once; the container health
check follows the worker's database and queue checks; worker logs are JSON lines."""

from __future__ import annotations

import json
import signal
import socket
import subprocess
from pathlib import Path

import pytest

from helpers.deploy import topology
from helpers.service import (
    PALOC,
    REPO,
    alive,
    free_port,
    wait_for,
    write_small_bag,
    write_small_map,
)
from paloc_server.client import Client

pytestmark = [pytest.mark.postgres, pytest.mark.redis]
PACED = {
    "PALOC_ENGINE": "helpers.service:paced_engine",
    "PALOC_TEST_FRAMES": "40",
    "PALOC_TEST_FRAME_S": "0.1",
}


def healthcheck(env: dict[str, str]) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [*PALOC, "worker", "--healthcheck"],
        env=env,
        capture_output=True,
        text=True,
        timeout=60,
        cwd=REPO,
    )


def test_sigterm_hands_the_run_back_and_another_worker_finishes_it(tmp_path: Path) -> None:
    with topology(
        tmp_path,
        1,
        PALOC_STALE_AFTER_SECONDS="600",
        PALOC_LOG_FORMAT="json",
        PALOC_TEST_JOURNAL=str(tmp_path / "journal"),
        **PACED,
    ) as (topo, token):
        client = Client(topo.url, token)
        seq = client.upload(write_small_bag(tmp_path / "s.bag"), "sequence")["resource_id"]
        pmap = client.upload(write_small_map(tmp_path / "m.pcd"), "map")["resource_id"]
        run = client.create_run(seq, pmap)
        running = wait_for(
            lambda: (r := client.run(run["id"]))["progress"].get("frames_done") and r,
            60,
            what="the run to be computing",
        )
        first = topo.workers[0]
        first.popen.send_signal(signal.SIGTERM)
        assert first.popen.wait(15) is not None
        # back in the queue well before the 600 s stale timeout: no reaper involved
        queued = wait_for(
            lambda: (r := client.run(run["id"]))["state"] == "queued" and r,
            10,
            what="the run to be handed back",
        )
        assert queued["attempts"][0]["outcome"] == "lost"
        assert queued["worker"] is None
        wait_for(lambda: not alive(running["worker_pid"]), 5, what="the compute process to die")
        second = topo.start_worker()
        done = client.wait(run["id"], poll_s=0.3, timeout_s=60)
        assert done["state"] == "succeeded"
        assert [a["outcome"] for a in done["attempts"]] == ["lost", "succeeded"]
        assert done["attempts"][1]["worker"].endswith(f":{second.pid}")
    records = [json.loads(line) for line in first.log.read_text().splitlines() if line.strip()]
    messages = [r["message"] for r in records]
    assert f"run {run['id']} attempt 1 started" in messages
    assert all(r["time"].endswith("+00:00") for r in records)


def test_health_check_follows_the_worker(tmp_path: Path) -> None:
    health = tmp_path / "worker-health"
    with topology(tmp_path, 0, PALOC_WORKER_HEALTH_FILE=str(health)) as (topo, _token):
        env = {**topo.service.env, "PALOC_WORKER_HEALTH_FILE": str(health)}
        before = healthcheck(env)
        assert before.returncode == 1 and "no health check has passed" in before.stderr
        worker = topo.start_worker()
        wait_for(
            lambda: healthcheck(env).returncode == 0,
            30,
            interval=0.5,
            what="the worker to report healthy",
        )
        worker.kill9()
        # stale after 3 reaper periods (0.5 s here) + 2 s
        wait_for(
            lambda: healthcheck(env).returncode == 1,
            15,
            interval=0.5,
            what="the killed worker to turn unhealthy",
        )
        assert "last good check" in healthcheck(env).stderr


def test_worker_without_its_queue_is_unhealthy(tmp_path: Path) -> None:
    health = tmp_path / "worker-health"
    with topology(tmp_path, 0) as (topo, _token):
        env = {**topo.service.env, "PALOC_WORKER_HEALTH_FILE": str(health)}
        topo.start_worker(
            PALOC_WORKER_HEALTH_FILE=str(health),
            PALOC_REDIS_URL=f"redis://127.0.0.1:{free_port()}/0",
        )
        wait_for(
            lambda: "health check failed" in topo.workers[0].tail(),
            30,
            what="the worker to notice Redis is unreachable",
        )
        assert healthcheck(env).returncode == 1
        assert not health.exists()


def test_worker_concurrency_from_the_environment(tmp_path: Path) -> None:
    """PALOC_WORKER_CONCURRENCY=2 (as compose sets it): one worker computes two runs at once."""
    with topology(
        tmp_path,
        0,
        PALOC_TEST_JOURNAL=str(tmp_path / "journal"),
        **{**PACED, "PALOC_TEST_FRAMES": "20"},
    ) as (topo, token):
        client = Client(topo.url, token)
        seq = client.upload(write_small_bag(tmp_path / "s.bag"), "sequence")["resource_id"]
        pmap = client.upload(write_small_map(tmp_path / "m.pcd"), "map")["resource_id"]
        ids = [client.create_run(seq, pmap)["id"] for _ in range(2)]
        worker = topo.start_worker(PALOC_WORKER_CONCURRENCY="2")
        wait_for(
            lambda: len(client.get("/runs", params={"state": "running"})) == 2,
            30,
            interval=0.1,
            what="both runs to be computing at once",
        )
        done = [client.wait(i, poll_s=0.3, timeout_s=60) for i in ids]
    assert [d["state"] for d in done] == ["succeeded", "succeeded"]
    assert {d["attempts"][0]["worker"] for d in done} == {f"{socket.gethostname()}:{worker.pid}"}
