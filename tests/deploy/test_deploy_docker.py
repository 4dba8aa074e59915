"""The deployment for real (issue 18): the image built from docker/Dockerfile, started by
docker/compose.yaml with PostgreSQL, Redis and three worker containers, then faults.

Run by ``scripts/deploy-check.sh``, which builds the images first and sets PALOC_DOCKER_TESTS=1
(skipped otherwise, and where no docker engine answers). One scenario, in order:
sign in with the admin password; upload a simulated 8 s VLP-16 sequence through tus while the
API container is restarted (the upload resumes at the server's offset, sha256 matching); queue
six real-engine runs and ``docker kill`` the worker container computing one of them; every run
finishes exactly once and its artifacts download with the sha256 the API lists; every
container of the image logs JSON lines; ``compose down`` + ``up`` keeps every run, artifact
and account (volumes); six more runs measure runs/hour with three containerised workers; then
``down --volumes`` leaves no container, network or volume of the project behind.
"""

from __future__ import annotations

import hashlib
import json
import os
import secrets
import subprocess
import time
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

import pytest

from helpers.deploy import simulate_mcr
from helpers.docker import Compose, docker, engine_reason, image_size_mb, in_image
from helpers.service import PALOC, REPO, wait_for
from paloc_server.client import Client, sidecar_overrides
from paloc_server.core.storage import sha256_file

pytestmark = [pytest.mark.docker, pytest.mark.slow]
RUNS = 6
WORKERS = 3
IMAGE = os.environ.get("PALOC_IMAGE", "paloc-gt:latest")
REPORT = os.environ.get("PALOC_DEPLOY_REPORT")
# where two installs of the same requirements may differ because their Python differs
INTERPRETER_DEPENDENT = {
    "setuptools": "the venv's seed, bundled with the interpreter (ensurepip)",
    "async-timeout": "redis requires it on Python before 3.11.3 only",
}


def report(line: str) -> None:
    """One line of the check's output: printed, and appended to PALOC_DEPLOY_REPORT."""
    print(line, flush=True)
    if REPORT:
        with open(REPORT, "a") as out:
            out.write(line + "\n")


@pytest.fixture(scope="module", autouse=True)
def engine() -> None:
    reason = engine_reason()
    if reason:
        pytest.skip(reason)
    if docker("image", "ls", "-q", IMAGE).strip() == "":
        pytest.skip(f"image {IMAGE} is not built (scripts/deploy-check.sh builds it)")


def test_image_is_lean_and_matches_the_readme_install() -> None:
    config = json.loads(docker("image", "inspect", IMAGE))[0]["Config"]
    assert config["User"] == "paloc"
    ids = in_image(IMAGE, "-c", "id -u; id -un", entrypoint="sh").split()
    assert ids == ["10001", "paloc"], ids
    compilers = in_image(
        IMAGE,
        "-c",
        "for c in gcc cc c++ g++ clang tcc gfortran; do command -v $c || true; done",
        entrypoint="sh",
    )
    assert compilers.strip() == "", f"compilers in the image: {compilers.split()}"
    image = versions(in_image(IMAGE, "version", "--packages"))
    host = versions(
        subprocess.run(
            [*PALOC, "version", "--packages"], capture_output=True, text=True, check=True, cwd=REPO
        ).stdout
    )
    differ = {n for n in image.keys() | host.keys() if image.get(n) != host.get(n)}
    assert differ <= set(INTERPRETER_DEPENDENT) | {"python"}, {
        n: (image.get(n), host.get(n)) for n in differ
    }
    report(
        f"image {IMAGE}: {image_size_mb(IMAGE):.0f} MB, user paloc (uid 10001), no compiler; "
        f"{len(image) - 2} packages of paloc[server], the same versions as this machine's "
        f"scripts/install.sh except the interpreter's own: "
        + ", ".join(f"{n} {image.get(n, '-')} vs {host.get(n, '-')}" for n in sorted(differ))
    )


def versions(output: str) -> dict[str, str]:
    """``paloc version --packages`` as {name: version} (python included)."""
    lines = output.strip().splitlines()[1:]  # the first line is paloc's own version
    return dict(line.split("==", 1) if "==" in line else line.split(" ", 1) for line in lines)


def trajectory_digests(client: Client, runs: list[dict[str, Any]], out: Path) -> dict[int, str]:
    """Downloads each run's trajectory from the API: its sha256 must be the listed one."""
    digests = {}
    for run in runs:
        artifact = next(a for a in run["artifacts"] if a["kind"] == "trajectory_tum")
        path = client.download(run["id"], "trajectory_tum", out / f"run{run['id']}.tum")
        digest = hashlib.sha256(path.read_bytes()).hexdigest()
        assert digest == artifact["sha256"], run["id"]
        poses = [line for line in path.read_text().splitlines() if line and line[0] != "#"]
        assert len(poses) == 80, (run["id"], len(poses))
        digests[run["id"]] = digest
    return digests


def queue(client: Client, seq: int, pmap: int, bag: Path) -> list[int]:
    """RUNS real-engine runs of the sequence on the map; their ids."""
    overrides = sidecar_overrides(bag)
    return [
        client.create_run(seq, pmap, preset="vlp16", overrides=overrides)["id"] for _ in range(RUNS)
    ]


def finish(client: Client, ids: list[int]) -> list[dict[str, Any]]:
    # generous: on a saturated 2-core machine a run took 400-700 s, and a re-queued one waits
    # behind the others (900 s per run was too short there)
    return [client.wait(run_id, poll_s=1, timeout_s=3600) for run_id in ids]


def utc_seconds(text: str) -> float:
    value = datetime.fromisoformat(text)
    return (value if value.tzinfo else value.replace(tzinfo=UTC)).timestamp()


def json_log_problems(compose: Compose) -> list[str]:
    """Every line of every API and worker container's log (killed ones too) is a JSON object;
    returns the offending lines."""
    bad = []
    for service in ("api", "worker"):
        for container in compose.containers(service, every=True):
            lines = [line for line in compose.logs(container).splitlines() if line.strip()]
            assert lines, f"{service} {container[:12]} logged nothing"
            for line in lines:
                try:
                    assert isinstance(json.loads(line), dict)
                except (ValueError, AssertionError):
                    bad.append(f"{service} {container[:12]}: {line[:200]}")
    return bad


def test_compose_deployment_with_faults(tmp_path: Path) -> None:
    password = secrets.token_urlsafe(12)
    compose = Compose(
        {
            "PALOC_IMAGE": IMAGE,
            "POSTGRES_IMAGE": os.environ.get("POSTGRES_IMAGE", "postgres:16-bookworm"),
            "REDIS_IMAGE": os.environ.get("REDIS_IMAGE", "redis:7-bookworm"),
            "POSTGRES_PASSWORD": secrets.token_hex(12),
            "PALOC_ADMIN_USERNAME": "admin",
            "PALOC_ADMIN_PASSWORD": password,
            "PALOC_WORKERS": str(WORKERS),
            # a killed worker's run is re-queued after this lease (30 s by default)
            "PALOC_STALE_AFTER_SECONDS": "10",
        }
    )
    healthy = {"postgres": 1, "redis": 1, "api": 1, "worker": WORKERS}
    sim = simulate_mcr(tmp_path / "sim", 8, timeout=600)
    bag, map_path = sim / "sequence.bag", sim / "map.pcd"
    try:
        started = time.monotonic()
        compose.up(WORKERS)
        waited = compose.wait_healthy(healthy, timeout=300)
        report(
            f"compose up --scale worker={WORKERS}: every container healthy after "
            f"{time.monotonic() - started:.0f} s (waiting for health {waited:.0f} s)"
        )
        client = Client.sign_in(compose.url, "admin", password)

        # tus upload of the sequence; the API container restarts after a quarter of it
        (api,) = compose.containers("api")
        offsets: list[int] = []
        restart: dict[str, float] = {}

        def restart_api_once(offset: int, length: int) -> None:
            offsets.append(offset)
            if not restart and offset >= length // 4:
                restart["offset"], restart["index"] = offset, len(offsets) - 1
                began = time.monotonic()
                docker("restart", "--time", "10", api, timeout=120)
                restart["seconds"] = time.monotonic() - began

        status = client.upload(bag, "sequence", chunk_bytes=2 * 1024**2, progress=restart_api_once)
        assert restart, "the upload ended before a quarter of it was sent"
        # the first offset the restarted API reported is where the upload stood before it
        assert offsets[restart["index"] + 1] == restart["offset"] > 0, offsets
        assert status["sha256"] == sha256_file(bag) == status["expected_sha256"]
        report(
            f"tus upload {bag.stat().st_size / 2**20:.1f} MiB: API container restarted at "
            f"{restart['offset'] / 2**20:.0f} MiB ({restart['seconds']:.1f} s), resumed there, "
            "sha256 matches"
        )
        seq = status["resource_id"]
        pmap = client.upload(map_path, "map")["resource_id"]

        # six runs; the worker container computing one of them is SIGKILLed mid-run
        first = time.monotonic()
        ids = queue(client, seq, pmap, bag)

        def computing() -> dict[str, Any] | None:
            for run in client.get("/runs", params={"state": "running"}):
                if (run["progress"].get("frames_done") or 0) >= 5:
                    return run
            return None

        victim_run = wait_for(computing, 600, interval=0.5, what="a run to be computing")
        hostname = victim_run["worker"].rsplit(":", 1)[0]
        (victim,) = [c for c in compose.containers("worker") if c.startswith(hostname)]
        docker("kill", victim)
        runs = finish(client, ids)
        makespan = time.monotonic() - first
        for run in runs:
            outcomes = [a["outcome"] for a in run["attempts"]]
            expected = ["lost", "succeeded"] if run["id"] == victim_run["id"] else ["succeeded"]
            assert run["state"] == "succeeded" and outcomes == expected, (run["id"], outcomes)
            assert {a["attempt"] for a in run["artifacts"]} == {run["attempts"][-1]["attempt"]}
        digests = trajectory_digests(client, runs, tmp_path / "before")
        report(
            f"{RUNS} runs, worker container {victim[:12]} SIGKILLed during run "
            f"{victim_run['id']}: all succeeded exactly once (that run: attempts lost, "
            f"succeeded) in {makespan:.0f} s; trajectories download with the listed sha256"
        )

        bad = json_log_problems(compose)
        assert not bad, bad[:5]
        report("logs of the api and every worker container (the killed one too): JSON lines")

        # down + up: the volumes keep the database, the queue and the artifacts
        began = time.monotonic()
        compose.run("down", "--timeout", "20")
        assert compose.containers(every=True) == []
        compose.up(WORKERS)
        compose.wait_healthy(healthy, timeout=300)
        client = Client.sign_in(compose.url, "admin", password)
        again = [client.run(i) for i in ids]
        assert [r["state"] for r in again] == ["succeeded"] * RUNS
        assert trajectory_digests(client, again, tmp_path / "after") == digests
        assert client.get(f"/sequences/{seq}")["id"] == seq
        report(
            f"compose down + up ({time.monotonic() - began:.0f} s): the account, {RUNS} runs "
            "and their artifacts are all there, same sha256"
        )

        first = time.monotonic()
        runs = finish(client, queue(client, seq, pmap, bag))
        makespan = time.monotonic() - first
        assert all(r["state"] == "succeeded" and len(r["attempts"]) == 1 for r in runs)
        computes = [
            utc_seconds(r["attempts"][0]["finished_at"])
            - utc_seconds(r["attempts"][0]["started_at"])
            for r in runs
        ]
        report(
            f"throughput, {WORKERS} worker containers: {RUNS} runs (8 s VLP-16, real engine) in "
            f"{makespan:.0f} s = {RUNS * 3600 / makespan:.0f} runs/hour, mean run "
            f"{sum(computes) / len(computes):.1f} s; load {os.getloadavg()[0]:.1f}"
        )
    except BaseException:
        report(f"failed; container logs in {compose.save_logs(tmp_path / 'container-logs')}")
        raise
    finally:
        left = compose.destroy()
    assert left == {"containers": [], "networks": [], "volumes": []}, left
    assert compose.leftovers() == {"containers": [], "networks": [], "volumes": []}
    report("compose down --volumes: no container, network or volume of the project left")
