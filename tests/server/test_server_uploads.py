"""tus uploads against a real API process: resume after a dropped connection and after the
API is killed, checksums, duplicates, size limits, and rejection of files that are not bags
or maps (with the reason)."""

from __future__ import annotations

import base64
import contextlib
import hashlib
import threading
import time
from pathlib import Path

import httpx
import numpy as np
import pytest

from helpers.service import (
    Service,
    start_service,
    stop_service,
    wait_for,
    write_small_bag,
    write_small_map,
)
from paloc_server.client import TUS, Client, ServiceError
from paloc_server.core.storage import sha256_file


@pytest.fixture(scope="module")
def service(tmp_path_factory: pytest.TempPathFactory):  # type: ignore[no-untyped-def]
    svc, token = start_service(
        tmp_path_factory.mktemp("uploads"), "sqlite", PALOC_MAX_UPLOAD_BYTES=str(64 * 1024**2)
    )
    svc.token = token  # type: ignore[attr-defined]
    yield svc
    stop_service(svc)


@pytest.fixture
def client(service: Service):  # type: ignore[no-untyped-def]
    c = Client(service.url, service.token)  # type: ignore[attr-defined]
    yield c
    c.close()


def b64(text: str) -> str:
    return base64.b64encode(text.encode()).decode()


def big_bag(path: Path) -> Path:
    """About 12 MB: large enough to interrupt mid-transfer."""
    return write_small_bag(path, scans=120, points=5000)


def test_upload_registers_sequence_with_reader_metadata(client: Client, tmp_path: Path) -> None:
    bag = write_small_bag(tmp_path / "walk.bag")
    status = client.upload(bag, "sequence", name="walk")
    assert status["state"] == "complete" and status["sha256"] == sha256_file(bag)
    sequence = client.get(f"/sequences/{status['resource_id']}")
    assert sequence["name"] == "walk"
    assert sequence["info"]["lidar_topic"] == "/points"
    assert sequence["info"]["scan_count"] == 5
    assert sequence["info"]["imu_topic"] == "/imu"
    assert sequence["info"]["duration"] == pytest.approx(0.49, abs=0.02)
    again = client.upload(bag, "sequence")
    assert again["duplicate"] is True and again["resource_id"] == status["resource_id"]


def test_map_metadata(client: Client, tmp_path: Path) -> None:
    status = client.upload(write_small_map(tmp_path / "m.pcd", 3000), "map")
    info = client.get(f"/maps/{status['resource_id']}")["info"]
    assert info["count"] == 3000
    assert all(-10 <= v <= 10 for v in info["extent_min"] + info["extent_max"])


def test_resume_after_dropped_connection(client: Client, tmp_path: Path) -> None:
    bag = write_small_bag(tmp_path / "resume.bag", scans=30)
    data = bag.read_bytes()
    url = client.create_upload(bag, "sequence", hashlib.sha256(data).hexdigest())
    half = len(data) // 2

    def body():  # type: ignore[no-untyped-def]
        yield data[:half]
        raise ConnectionError("cable pulled")  # the connection dies mid-PATCH

    with pytest.raises((httpx.HTTPError, ConnectionError)):
        client.http.patch(
            url,
            content=body(),
            headers={
                **TUS,
                "Upload-Offset": "0",
                "Content-Type": "application/offset+octet-stream",
                "Content-Length": str(len(data)),
            },
        )
    offset = wait_for(
        lambda: int(client.http.head(url, headers=TUS).headers["Upload-Offset"]) or None,
        5,
        what="offset",
    )
    assert 0 < offset <= half
    status = client.upload(bag, "sequence")  # finds the unfinished upload by sha256
    assert status["id"] == url.rsplit("/", 1)[1]
    assert status["sha256"] == hashlib.sha256(data).hexdigest()
    assert status["state"] == "complete"


def test_resume_after_api_is_killed(tmp_path: Path) -> None:
    service, token = start_service(tmp_path / "svc", "sqlite")
    try:
        client = Client(service.url, token)
        bag = big_bag(tmp_path / "big.bag")
        sha = sha256_file(bag)
        url = client.create_upload(bag, "sequence", sha)
        length = bag.stat().st_size

        def slow_body():  # type: ignore[no-untyped-def]
            with open(bag, "rb") as handle:
                while block := handle.read(256 * 1024):
                    yield block
                    time.sleep(0.02)

        def send() -> None:
            with contextlib.suppress(httpx.HTTPError):
                client.http.patch(
                    url,
                    content=slow_body(),
                    headers={
                        **TUS,
                        "Upload-Offset": "0",
                        "Content-Length": str(length),
                        "Content-Type": "application/offset+octet-stream",
                    },
                )

        sender = threading.Thread(target=send)
        sender.start()
        part = service.root / "data" / "storage" / "uploads" / f"{url.rsplit('/', 1)[1]}.part"
        wait_for(
            lambda: part.exists() and part.stat().st_size >= 4 * 1024**2, 30, what="4 MiB on disk"
        )
        service.api.kill9()
        sender.join(30)
        service.start_api()
        offset = int(client.http.head(url, headers=TUS).headers["Upload-Offset"])
        assert 0 < offset < length
        status = client.upload(bag, "sequence")
        assert status["id"] == url.rsplit("/", 1)[1]
        assert status["sha256"] == sha and status["state"] == "complete"
        stored = client.get(f"/sequences/{status['resource_id']}")
        assert stored["sha256"] == sha and stored["size"] == length
    finally:
        stop_service(service)


def test_chunk_checksum_mismatch_is_rejected_and_rolled_back(
    client: Client, tmp_path: Path
) -> None:
    bag = write_small_bag(tmp_path / "ck.bag")
    data = bag.read_bytes()
    url = client.create_upload(bag, "sequence", hashlib.sha256(data).hexdigest())
    wrong = base64.b64encode(hashlib.sha256(b"other").digest()).decode()
    response = client.http.patch(
        url,
        content=data[:1000],
        headers={
            **TUS,
            "Upload-Offset": "0",
            "Content-Type": "application/offset+octet-stream",
            "Upload-Checksum": f"sha256 {wrong}",
        },
    )
    assert response.status_code == 460 and "Checksum" in response.json()["detail"]
    assert client.http.head(url, headers=TUS).headers["Upload-Offset"] == "0"
    right = base64.b64encode(hashlib.sha256(data[:1000]).digest()).decode()
    response = client.http.patch(
        url,
        content=data[:1000],
        headers={
            **TUS,
            "Upload-Offset": "0",
            "Content-Type": "application/offset+octet-stream",
            "Upload-Checksum": f"sha256 {right}",
        },
    )
    assert response.status_code == 204 and response.headers["Upload-Offset"] == "1000"


def test_whole_file_sha256_mismatch_is_rejected(client: Client, tmp_path: Path) -> None:
    bag = write_small_bag(tmp_path / "sha.bag")
    status_url = client.create_upload(bag, "sequence", "0" * 64)
    response = client.http.patch(
        status_url,
        content=bag.read_bytes(),
        headers={**TUS, "Upload-Offset": "0", "Content-Type": "application/offset+octet-stream"},
    )
    assert response.status_code == 204
    status = client.http.get(status_url).json()
    assert status["state"] == "rejected" and "sha256 mismatch" in status["reason"]


def test_wrong_offset_conflicts(client: Client, tmp_path: Path) -> None:
    bag = write_small_bag(tmp_path / "off.bag")
    url = client.create_upload(bag, "sequence", sha256_file(bag))
    response = client.http.patch(
        url,
        content=b"abc",
        headers={**TUS, "Upload-Offset": "10", "Content-Type": "application/offset+octet-stream"},
    )
    assert response.status_code == 409 and response.json()["detail"]


def test_size_limit(client: Client) -> None:
    response = client.http.post(
        "/api/v1/uploads",
        headers={
            **TUS,
            "Upload-Length": str(65 * 1024**2),
            "Upload-Metadata": f"kind {b64('sequence')},filename {b64('x.bag')}",
        },
    )
    assert response.status_code == 413 and "limit" in response.json()["detail"]
    caps = client.http.options("/api/v1/uploads")
    assert caps.headers["Tus-Max-Size"] == str(64 * 1024**2)
    assert "creation" in caps.headers["Tus-Extension"]


def test_body_past_upload_length(client: Client, tmp_path: Path) -> None:
    bag = write_small_bag(tmp_path / "past.bag")
    url = client.create_upload(bag, "sequence", sha256_file(bag))
    response = client.http.patch(
        url,
        content=bag.read_bytes() + b"extra",
        headers={**TUS, "Upload-Offset": "0", "Content-Type": "application/offset+octet-stream"},
    )
    assert response.status_code == 413


def _rejection(client: Client, path: Path, kind: str) -> str:
    with pytest.raises(ServiceError) as caught:
        client.upload(path, kind)
    assert caught.value.status == 422
    return str(caught.value)


def test_not_a_bag(client: Client, tmp_path: Path) -> None:
    path = tmp_path / "notes.bag"
    path.write_bytes(b"this is not a rosbag\n" * 100)
    assert "notes.bag" in _rejection(client, path, "sequence")


def test_truncated_bag(client: Client, tmp_path: Path) -> None:
    bag = write_small_bag(tmp_path / "full.bag", scans=20)
    cut = tmp_path / "cut.bag"
    cut.write_bytes(bag.read_bytes()[: bag.stat().st_size // 3])
    assert "cut.bag" in _rejection(client, cut, "sequence")


def test_garbage_map(client: Client, tmp_path: Path) -> None:
    path = tmp_path / "noise.pcd"
    path.write_bytes(np.random.default_rng(3).bytes(20000))
    assert "noise.pcd" in _rejection(client, path, "map")


def test_wrong_extension_and_bad_metadata(client: Client) -> None:
    for meta, status in (
        (f"kind {b64('sequence')},filename {b64('x.zip')}", 415),
        (f"kind {b64('video')},filename {b64('x.bag')}", 400),
        ("kind !!notbase64!!", 400),
        (f"kind {b64('map')}", 400),
    ):
        response = client.http.post(
            "/api/v1/uploads", headers={**TUS, "Upload-Length": "10", "Upload-Metadata": meta}
        )
        assert response.status_code == status, (meta, response.text)
        assert response.json()["detail"]
    missing_version = client.http.post("/api/v1/uploads", headers={"Upload-Length": "10"})
    assert missing_version.status_code == 412


def test_admin_prunes_unfinished_uploads(service: Service, client: Client, tmp_path: Path) -> None:
    bag = write_small_bag(tmp_path / "stale.bag")
    url = client.create_upload(bag, "sequence", sha256_file(bag))
    client.http.patch(
        url,
        content=bag.read_bytes()[:100],
        headers={**TUS, "Upload-Offset": "0", "Content-Type": "application/offset+octet-stream"},
    )
    part = service.root / "data" / "storage" / "uploads" / f"{url.rsplit('/', 1)[1]}.part"
    assert part.exists()
    assert "pruned 0" in service.cli("admin", "prune-uploads", "--older-than-days", "1")
    assert "pruned" in service.cli("admin", "prune-uploads", "--older-than-days", "0")
    assert not part.exists()
    assert client.http.head(url, headers=TUS).status_code == 404


def upload_as(client: Client, data: bytes, kind: str, filename: str) -> httpx.Response:
    """Create and send a whole upload under ``filename`` (which may not exist on any disk);
    returns the creation response, or the final status once the bytes are in."""
    created = client.http.post(
        "/api/v1/uploads",
        headers={
            **TUS,
            "Upload-Length": str(len(data)),
            "Upload-Metadata": f"kind {b64(kind)},filename {b64(filename)}",
        },
    )
    if created.status_code != 201:
        return created
    url = httpx.URL(created.headers["Location"]).path
    patched = client.http.patch(
        url,
        content=data,
        headers={**TUS, "Upload-Offset": "0", "Content-Type": "application/offset+octet-stream"},
    )
    assert patched.status_code == 204, patched.text
    return client.http.get(url)


@pytest.mark.parametrize(
    "filename",
    [
        "m" * 300 + ".pcd",  # over 255 bytes: was a 500 (OSError), now cut keeping .pcd
        "é" * 200 + ".pcd",  # over 255 bytes of UTF-8, cut on a character boundary
        "a\x00b" + "c" * 300 + ".pcd",  # a NUL byte in what used to be the cut name
        "dir/../..\\evil\x1b[31m.pcd",  # directories and a terminal escape
    ],
)
def test_awkward_file_names_are_cleaned_and_keep_their_extension(
    client: Client, tmp_path: Path, filename: str
) -> None:
    data = write_small_map(tmp_path / "m.pcd", 1000 + len(filename)).read_bytes()
    status = upload_as(client, data, "map", filename)
    assert status.status_code == 200, status.text
    body = status.json()
    assert body["state"] == "complete", body
    stored = client.get(f"/maps/{body['resource_id']}")["filename"]
    assert stored.endswith(".pcd") and len(stored.encode()) <= 255
    assert not any(ord(ch) < 32 or ch in "/\\" for ch in stored), repr(stored)


def test_empty_and_unprintable_uploads_are_refused(client: Client) -> None:
    empty = upload_as(client, b"", "sequence", "empty.bag")
    assert empty.status_code == 400 and "Upload-Length" in empty.json()["detail"]
    unprintable = upload_as(client, b"x" * 10, "map", "\x00\x01\x02")
    assert unprintable.status_code == 400 and "filename" in unprintable.json()["detail"]
    assert not any(u["filename"] in ("empty.bag", "") for u in client.get("/uploads"))


def test_rejections_name_the_users_file_not_a_server_path(
    service: Service, client: Client, tmp_path: Path
) -> None:
    path = tmp_path / "broken.ply"
    path.write_bytes(
        b"ply\nformat ascii 1.0\nelement vertex 5\nproperty float x\nend_header\n1\n2\n"
    )
    reason = _rejection(client, path, "map")
    assert "broken.ply" in reason
    assert str(service.root) not in reason and "/uploads/" not in reason, reason


def test_sequences_and_maps_download_for_owner_and_shares_only(
    service: Service, client: Client, tmp_path: Path
) -> None:
    bag = write_small_bag(tmp_path / "mine.bag", scans=7)
    sequence = client.upload(bag, "sequence")["resource_id"]
    response = client.http.get(f"/api/v1/sequences/{sequence}/file")
    assert response.status_code == 200 and response.content == bag.read_bytes()
    assert response.headers["X-Sha256"] == sha256_file(bag)
    assert "mine.bag" in response.headers["Content-Disposition"]
    other = Client(service.url, service.create_user("ulla"))
    assert other.http.get(f"/api/v1/sequences/{sequence}/file").status_code == 404
    client.post(f"/sequences/{sequence}/shares", json={"username": "ulla"})
    assert other.http.get(f"/api/v1/sequences/{sequence}/file").content == bag.read_bytes()
    pmap = client.upload(write_small_map(tmp_path / "mine.pcd", 1234), "map")["resource_id"]
    assert (
        client.http.get(f"/api/v1/maps/{pmap}/file").content == (tmp_path / "mine.pcd").read_bytes()
    )
    assert other.http.get(f"/api/v1/maps/{pmap}/file").status_code == 404
