"""The service survives its own processes dying: ``paloc serve`` restarts its embedded worker
(also one stopped with SIGSTOP) and hands its runs back, a killed ``paloc serve`` takes its
worker along, the API reaps runs when no worker is left, ``/readyz`` and ``/healthz`` tell
whether a worker is alive, a killed compute process is retried, and lost attempts leave no
work directory behind. Real processes killed with SIGKILL, the paced stand-in engine, SQLite."""

from __future__ import annotations

import os
import signal
from pathlib import Path

import httpx
import pytest

from helpers.service import (
    PALOC,
    Proc,
    Service,
    alive,
    free_port,
    journal,
    service_env,
    start_service,
    stop_service,
    wait_for,
    write_small_bag,
    write_small_map,
)
from paloc_server.client import Client


def children(pid: int) -> list[int]:
    """Live child processes of ``pid``, whichever of its threads started them."""
    found = []
    for task in Path(f"/proc/{pid}/task").iterdir():
        found += [int(p) for p in (task / "children").read_text().split()]
    return [p for p in found if alive(p)]


def upload_inputs(client: Client, root: Path) -> tuple[int, int]:
    seq = client.upload(write_small_bag(root / "s.bag"), "sequence")["resource_id"]
    pmap = client.upload(write_small_map(root / "m.pcd"), "map")["resource_id"]
    return seq, pmap


def computing(client: Client, run_id: int, frames: int = 3) -> dict:
    return wait_for(
        lambda: (
            (r := client.run(run_id))["state"] == "running"
            and (r["progress"].get("frames_done") or 0) >= frames
            and r
        ),
        60,
        what=f"run {run_id} to be computing",
    )


class Serve:
    """``paloc serve`` with the paced engine on a fixed data directory (restartable)."""

    def __init__(self, root: Path, frames: int = 30):
        self.root = root
        self.port = free_port()
        self.url = f"http://127.0.0.1:{self.port}"
        self.env = service_env(
            root / "data",
            PALOC_ENGINE="helpers.service:paced_engine",
            PALOC_TEST_JOURNAL=str(root / "journal"),
            PALOC_TEST_FRAMES=str(frames),
            PALOC_TEST_FRAME_S="0.1",
            PALOC_WORKER_RESTART_MAX_SECONDS="1",
        )
        self.proc: Proc | None = None

    def start(self) -> Proc:
        self.proc = Proc(
            [*PALOC, "serve", "--port", str(self.port), "--data-dir", str(self.root / "data")],
            self.env,
            self.root / "serve.log",
        )
        wait_for(lambda: self.ready(), 60, what="a worker behind paloc serve")
        return self.proc

    def ready(self) -> bool:
        try:
            return httpx.get(f"{self.url}/readyz", timeout=2).status_code == 200
        except httpx.TransportError:
            return False

    def worker_pid(self) -> int:
        assert self.proc is not None
        return wait_for(lambda: children(self.proc.pid), 30, what="the embedded worker")[0]

    def stop(self) -> None:
        if self.proc is not None:
            self.proc.stop()


@pytest.fixture
def serve(tmp_path: Path):  # type: ignore[no-untyped-def]
    started = Serve(tmp_path)
    yield started
    started.stop()


def test_killed_embedded_worker_is_restarted_and_its_run_finishes_once(serve: Serve) -> None:
    serve.start()
    client = Client(serve.url, Service(serve.root, serve.env).create_user("root", "admin"))
    seq, pmap = upload_inputs(client, serve.root)
    run = client.create_run(seq, pmap)
    computing(client, run["id"])
    victim = serve.worker_pid()
    os.kill(victim, signal.SIGKILL)
    # reaped (no zombie left), replaced by a new worker, the run handed back without
    # waiting for its lease to expire (PALOC_STALE_AFTER_SECONDS=3 here; far less)
    wait_for(lambda: not os.path.exists(f"/proc/{victim}"), 5, what="the dead worker reaped")
    replacement = wait_for(
        lambda: [p for p in children(serve.proc.pid) if p != victim],
        15,  # type: ignore[union-attr]
        what="a new embedded worker",
    )[0]
    requeued = wait_for(
        lambda: (r := client.run(run["id"]))["attempt"] == 2 and r,
        15,
        what="the run to be claimed again",
    )
    assert requeued["attempts"][0]["outcome"] == "lost"
    done = client.wait(run["id"], poll_s=0.3, timeout_s=60)
    assert done["state"] == "succeeded"
    assert done["worker"].endswith(f":{replacement}")
    assert [a["outcome"] for a in done["attempts"]] == ["lost", "succeeded"]
    assert sum(e.startswith("finish") for e in journal(serve)) == 1
    health = httpx.get(f"{serve.url}/healthz").json()
    assert health["status"] == "ok" and health["workers"] == 1


def test_stopped_embedded_worker_is_killed_and_replaced_and_its_run_finishes(
    tmp_path: Path,
) -> None:
    """A worker that is alive but makes no progress (SIGSTOP) is killed with SIGKILL within
    its lease (PALOC_STALE_AFTER_SECONDS=3 here), its compute process goes with it, a new
    worker takes over and the run is computed again (the lost attempt counts as a retry)."""
    serve = Serve(tmp_path, frames=100)  # 10 s: the stopped worker's attempt cannot finish
    try:
        _stopped_worker_is_replaced(serve)
    finally:
        serve.stop()


def _stopped_worker_is_replaced(serve: Serve) -> None:
    serve.start()
    client = Client(serve.url, Service(serve.root, serve.env).create_user("root", "admin"))
    seq, pmap = upload_inputs(client, serve.root)
    run = client.create_run(seq, pmap)
    running = computing(client, run["id"])
    victim, compute = serve.worker_pid(), running["worker_pid"]
    os.kill(victim, signal.SIGSTOP)
    try:  # within its lease and a check period (3.3 s measured); the bound only stops a hang
        wait_for(
            lambda: not os.path.exists(f"/proc/{victim}"), 15, what="the stopped worker killed"
        )
    finally:
        if os.path.exists(f"/proc/{victim}"):
            os.kill(victim, signal.SIGKILL)  # not left stopped behind a failed test
    wait_for(lambda: not alive(compute), 5, what="its compute process to die with it")
    replacement = wait_for(
        lambda: [p for p in children(serve.proc.pid) if p != victim],  # type: ignore[union-attr]
        15,
        what="a new embedded worker",
    )[0]
    done = client.wait(run["id"], poll_s=0.3, timeout_s=90)
    assert done["state"] == "succeeded"
    assert done["worker"].endswith(f":{replacement}")
    assert [a["outcome"] for a in done["attempts"]] == ["lost", "succeeded"]
    assert sum(e.startswith("finish") for e in journal(serve)) == 1
    assert "made no progress" in serve.proc.log.read_text()  # type: ignore[union-attr]


def test_killed_serve_takes_its_worker_along_and_the_run_survives(serve: Serve) -> None:
    proc = serve.start()
    client = Client(serve.url, Service(serve.root, serve.env).create_user("root", "admin"))
    seq, pmap = upload_inputs(client, serve.root)
    run = client.create_run(seq, pmap)
    running = computing(client, run["id"])
    worker, compute = serve.worker_pid(), running["worker_pid"]
    proc.kill9()
    # the compute process stops at once, before it could finish (30 frames at 0.1 s)
    wait_for(lambda: not alive(compute), 2.5, what="the compute process to die with serve")
    wait_for(lambda: not alive(worker), 15, what="the worker to exit with serve")
    serve.start()  # as systemd or compose would
    done = client.wait(run["id"], poll_s=0.3, timeout_s=90)
    assert done["state"] == "succeeded"
    assert [a["outcome"] for a in done["attempts"]] == ["lost", "succeeded"]
    assert sum(e.startswith("finish") for e in journal(serve)) == 1


def test_api_reaps_without_workers_and_readyz_says_so(tmp_path: Path) -> None:
    service, token = start_service(
        tmp_path / "svc",
        "sqlite",
        PALOC_ENGINE="helpers.service:paced_engine",
        PALOC_TEST_JOURNAL=str(tmp_path / "journal"),
        PALOC_TEST_FRAMES="30",
        PALOC_TEST_FRAME_S="0.1",
    )
    try:
        client = Client(service.url, token)
        seq, pmap = upload_inputs(client, tmp_path)
        not_ready = httpx.get(f"{service.url}/readyz")
        assert not_ready.status_code == 503 and not_ready.json()["workers"] == 0
        assert httpx.get(f"{service.url}/healthz").json()["status"] == "degraded"
        worker = service.start_worker()
        wait_for(
            lambda: httpx.get(f"{service.url}/readyz").status_code == 200,
            30,
            what="/readyz to see the worker",
        )
        run = client.create_run(seq, pmap)
        computing(client, run["id"])
        worker.kill9()
        work = service.root / "data" / "storage" / "work" / f"run-{run['id']}" / "attempt-1"
        assert work.exists()
        # no worker is left: the API's own reaper re-queues the run once its lease expires
        # (3 s) and removes the lost attempt's work directory, keeping its log
        queued = wait_for(
            lambda: (r := client.run(run["id"]))["state"] == "queued" and r,
            15,
            what="the API's reaper to re-queue the run",
        )
        assert queued["attempts"][0]["outcome"] == "lost"
        ready = wait_for(
            lambda: (r := httpx.get(f"{service.url}/readyz")).status_code == 503 and r.json(),
            15,
            what="/readyz to notice the dead worker",
        )
        assert ready["queued"] == 1 and ready["oldest_queued_s"] >= 0
        wait_for(lambda: not work.exists(), 15, what="the lost attempt's work directory removed")
        assert "paced engine" in client.http.get(f"/api/v1/runs/{run['id']}/logs?attempt=1").text
        service.start_worker()
        done = client.wait(run["id"], poll_s=0.3, timeout_s=60)
        assert done["state"] == "succeeded" and done["attempt"] == 2
        assert sum(e.startswith("finish") for e in journal(service)) == 1
        assert not (service.root / "data" / "storage" / "work" / f"run-{run['id']}").exists()
    finally:
        stop_service(service)


def test_killed_compute_process_is_retried_once(tmp_path: Path) -> None:
    service, token = start_service(
        tmp_path / "svc",
        "sqlite",
        PALOC_ENGINE="helpers.service:paced_engine",
        PALOC_TEST_JOURNAL=str(tmp_path / "journal"),
        PALOC_TEST_FRAMES="20",
        PALOC_TEST_FRAME_S="0.1",
    )
    try:
        client = Client(service.url, token)
        seq, pmap = upload_inputs(client, tmp_path)
        service.start_worker()
        run = client.create_run(seq, pmap)
        os.kill(computing(client, run["id"])["worker_pid"], signal.SIGKILL)
        done = client.wait(run["id"], poll_s=0.3, timeout_s=60)
        assert done["state"] == "succeeded"
        assert [a["outcome"] for a in done["attempts"]] == ["failed", "succeeded"]
        assert "killed (SIGKILL)" in done["attempts"][0]["error"]
        assert sum(e.startswith("finish") for e in journal(service)) == 1
    finally:
        stop_service(service)


def test_a_map_of_random_points_fails_once_with_one_line(tmp_path: Path) -> None:
    """The real engine on a map it cannot localise in: one attempt, a one-line reason that
    names no server path (it used to fail three attempts with a raw exception)."""
    service, token = start_service(tmp_path / "svc", "sqlite")
    try:
        client = Client(service.url, token)
        seq, pmap = upload_inputs(client, tmp_path)  # the map is uniform random points
        service.start_worker()
        run = client.wait(client.create_run(seq, pmap)["id"], poll_s=0.3, timeout_s=180)
        assert run["state"] == "failed" and run["attempt"] == 1, run
        assert run["error"] and "\n" not in run["error"] and "Traceback" not in run["error"]
        assert str(service.root) not in run["error"] and "/blobs/" not in run["error"]
    finally:
        stop_service(service)
