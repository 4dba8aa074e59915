"""Upload validation runs in a child process with a memory and a wall-time limit and outside
any database transaction: a validation over either limit rejects the upload with a reason
naming the limit (never a server error), and other writes go through while a validation is
in progress. Real API process, stand-in validators (``helpers.validators``)."""

from __future__ import annotations

import os
import threading
import time
from pathlib import Path

import httpx
import pytest

from helpers.service import Service, start_service, stop_service, wait_for, write_small_map
from paloc_server.client import TUS, Client
from paloc_server.core.config import Settings
from paloc_server.core.storage import sha256_file
from paloc_server.services.validate_child import Limits

TIME_LIMIT_S = 6
MEMORY_LIMIT = 1536 * 1024**2  # address space: the readers' libraries take about 1 GB


@pytest.fixture(scope="module")
def service(tmp_path_factory: pytest.TempPathFactory):  # type: ignore[no-untyped-def]
    root = tmp_path_factory.mktemp("upload-limits")
    svc, token = start_service(
        root,
        "sqlite",
        PALOC_UPLOAD_VALIDATOR="helpers.validators:staged",
        PALOC_UPLOAD_VALIDATION_SECONDS=str(TIME_LIMIT_S),
        PALOC_UPLOAD_VALIDATION_MEMORY_BYTES=str(MEMORY_LIMIT),
        PALOC_TEST_GATE=str(root / "gate"),
    )
    svc.token = token  # type: ignore[attr-defined]
    yield svc
    stop_service(svc)


@pytest.fixture
def client(service: Service):  # type: ignore[no-untyped-def]
    c = Client(service.url, service.token)  # type: ignore[attr-defined]
    yield c
    c.close()


def _send(client: Client, path: Path) -> httpx.Response:
    """Create an upload of ``path`` and send it in one PATCH; the PATCH returns once the
    upload was validated."""
    url = client.create_upload(path, "map", sha256_file(path))
    return client.http.patch(
        url,
        content=path.read_bytes(),
        headers={**TUS, "Upload-Offset": "0", "Content-Type": "application/offset+octet-stream"},
        timeout=120,
    )


def _status(client: Client, response: httpx.Response) -> dict:
    return client.get(response.request.url.path.removeprefix("/api/v1"))


def test_default_limits_are_sized_to_the_machine() -> None:
    ram = os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES")
    limits = Limits.from_settings(Settings())
    assert limits.memory_bytes == max(2 * 1024**3, min(4 * 1024**3, ram // 2))
    assert limits.seconds == 120
    assert (
        Limits.from_settings(Settings(upload_validation_memory_bytes=10**9)).memory_bytes == 10**9
    )


def test_real_validation_in_the_child_registers_the_map(client: Client, tmp_path: Path) -> None:
    status = client.upload(write_small_map(tmp_path / "plain.pcd", 1500), "map")
    assert status["state"] == "complete"
    assert client.get(f"/maps/{status['resource_id']}")["info"]["count"] == 1500


def test_validation_over_the_time_limit_is_rejected_naming_the_limit(
    client: Client, tmp_path: Path
) -> None:
    started = time.monotonic()
    response = _send(client, write_small_map(tmp_path / "sleepy.pcd"))
    assert response.status_code == 204, response.text
    assert time.monotonic() - started < TIME_LIMIT_S + 30
    status = _status(client, response)
    assert status["state"] == "rejected"
    assert status["reason"] == f"sleepy.pcd: validation exceeded the {TIME_LIMIT_S} s time limit"
    assert client.get("/users/me")["username"] == "admin"  # the API is fine


def test_memory_hungry_validation_is_stopped_naming_the_limit(
    service: Service, client: Client, tmp_path: Path
) -> None:
    response = _send(client, write_small_map(tmp_path / "hungry.pcd"))
    assert response.status_code == 204, response.text
    status = _status(client, response)
    assert status["state"] == "rejected"
    assert status["reason"] == "hungry.pcd: validation exceeded the 1.5 GB memory limit"
    part = service.root / "data" / "storage" / "uploads" / f"{status['id']}.pcd"
    assert not part.exists()  # nothing left behind


def test_crashed_validation_is_a_rejection_not_a_server_error(
    client: Client, tmp_path: Path
) -> None:
    response = _send(client, write_small_map(tmp_path / "crashy.pcd"))
    assert response.status_code == 204, response.text
    status = _status(client, response)
    assert status["state"] == "rejected"
    assert status["reason"].startswith("crashy.pcd: validation crashed (SIGSEGV)")


def test_other_writes_complete_while_a_validation_runs(
    service: Service, client: Client, tmp_path: Path
) -> None:
    gate = Path(service.env["PALOC_TEST_GATE"])
    path = write_small_map(tmp_path / "gated.pcd", 2500)
    outcome: dict[str, httpx.Response] = {}
    sender = threading.Thread(target=lambda: outcome.update(patch=_send(client, path)))
    sender.start()
    try:
        wait_for(lambda: Path(f"{gate}.started").exists(), 30, what="the validation to start")
        other = Client(service.url, service.token)  # type: ignore[attr-defined]
        try:
            token = other.post("/tokens", json={"name": "during validation"})
            assert token["token"]
            fresh = Client(service.url, token["token"])
            assert fresh.get("/users/me")["username"] == "admin"
            assert fresh.post("/tokens", json={"name": "second"})["token"]
            fresh.close()
        finally:
            other.close()
        # all of that happened while the validation was still waiting at its gate
        assert sender.is_alive() and "patch" not in outcome
    finally:
        Path(f"{gate}.open").touch()
        sender.join(60)
    assert outcome["patch"].status_code == 204
    status = _status(client, outcome["patch"])
    assert status["state"] == "complete", status
    assert client.get(f"/maps/{status['resource_id']}")["info"]["count"] == 2500
