"""The API behind a reverse proxy, as the image runs it (``paloc serve --workers 0``):
``X-Forwarded-Proto``/``-Host``/``-For`` from a trusted peer shape the URLs the API generates
(the tus ``Location`` header) and the client address in the access log; from an untrusted peer
they are ignored. The same server logs in JSON lines (``PALOC_LOG_FORMAT=json``)."""

from __future__ import annotations

import base64
import json
from pathlib import Path

import httpx

from helpers.deploy import start_serve_api
from helpers.service import Service, service_env

FORWARDED = {
    "X-Forwarded-Proto": "https",
    "X-Forwarded-Host": "gt.lab.example",
    "X-Forwarded-For": "203.0.113.7",
}


def create_upload(service: Service, token: str) -> httpx.Response:
    metadata = ",".join(
        f"{k} {base64.b64encode(v.encode()).decode()}"
        for k, v in (("kind", "sequence"), ("filename", "walk.bag"))
    )
    return httpx.post(
        f"{service.url}/api/v1/uploads",
        timeout=10,
        headers={
            **FORWARDED,
            "Authorization": f"Bearer {token}",
            "Tus-Resumable": "1.0.0",
            "Upload-Length": "100",
            "Upload-Metadata": metadata,
        },
    )


def serve(root: Path, **extra: str) -> tuple[Service, str]:
    service = Service(root, service_env(root / "data", **extra))
    start_serve_api(service)
    return service, service.create_user("admin", "admin")


def test_forwarded_headers_from_a_trusted_proxy(tmp_path: Path) -> None:
    service, token = serve(tmp_path, PALOC_FORWARDED_ALLOW_IPS="127.0.0.1", PALOC_LOG_FORMAT="json")
    try:
        response = create_upload(service, token)
        assert response.status_code == 201, response.text
        location = response.headers["Location"]
        assert location.startswith("https://gt.lab.example/api/v1/uploads/"), location
        # the Location works through the proxy: its path is the upload's status resource
        path = httpx.URL(location).path
        status = httpx.get(
            f"{service.url}{path}", timeout=10, headers={"Authorization": f"Bearer {token}"}
        )
        assert status.status_code == 200 and status.json()["state"] == "uploading"
    finally:
        service.stop()
    lines = [line for line in service.api.log.read_text().splitlines() if line.strip()]
    records = [json.loads(line) for line in lines]  # every line is a JSON object
    assert {"time", "level", "logger", "message"} <= set(records[0])
    access = [
        r
        for r in records
        if r["logger"] == "uvicorn.access" and "POST /api/v1/uploads" in r["message"]
    ]
    assert len(access) == 1 and "203.0.113.7" in access[0]["message"], access
    assert any("serving on" in r["message"] for r in records)


def test_forwarded_headers_from_an_untrusted_peer_are_ignored(tmp_path: Path) -> None:
    service, token = serve(tmp_path, PALOC_FORWARDED_ALLOW_IPS="10.9.8.7")
    try:
        response = create_upload(service, token)
        assert response.status_code == 201, response.text
        assert response.headers["Location"].startswith(f"{service.url}/api/v1/uploads/")
    finally:
        service.stop()
    log = service.api.log.read_text()
    assert "203.0.113.7" not in log
    assert "POST /api/v1/uploads" in log and not log.lstrip().startswith("{")


def sign_in(service: Service, name: str, forwarded_for: str) -> httpx.Response:
    return httpx.post(
        f"{service.url}/api/v1/auth/login",
        json={"username": name, "password": "a guess"},
        headers={"X-Forwarded-For": forwarded_for},
        timeout=30,
    )


def test_by_default_no_peer_is_trusted_so_the_address_limit_holds(tmp_path: Path) -> None:
    """A loopback peer's ``X-Forwarded-For`` chose the address the sign-in limit counts: one
    new address per guess was unlimited guessing. Trusted only where a setting names them."""
    for name in ("default", "trusting"):
        (tmp_path / name).mkdir()
    service, token = serve(tmp_path / "default", PALOC_SIGN_IN_FAILURES_PER_ADDRESS="3")
    try:
        codes = [sign_in(service, f"user{i}", f"198.51.100.{i}").status_code for i in range(5)]
        assert codes == [401, 401, 401, 429, 429], codes
        location = create_upload(service, token).headers["Location"]
        assert location.startswith(f"{service.url}/api/v1/uploads/"), location
    finally:
        service.stop()
    assert "203.0.113.7" not in service.api.log.read_text()
    trusting, _ = serve(
        tmp_path / "trusting",
        PALOC_SIGN_IN_FAILURES_PER_ADDRESS="3",
        PALOC_FORWARDED_ALLOW_IPS="127.0.0.1",
    )
    try:  # behind a named proxy the forwarded address is the client's, and counted as such
        codes = [sign_in(trusting, f"user{i}", f"198.51.100.{i}").status_code for i in range(5)]
        assert codes == [401] * 5, codes
        same = [sign_in(trusting, f"other{i}", "198.51.100.200").status_code for i in range(4)]
        assert same == [401, 401, 401, 429], same
    finally:
        trusting.stop()
