"""Bad requests get a 4xx with a JSON ``detail``, never a 500: malformed JSON, wrong
types, unknown or out-of-range ids, unknown presets and overrides, unknown endpoints, and a
bounded schemathesis run over the whole OpenAPI document."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import httpx
import pytest
from test_server_harness import (
    Service,
    start_service,
    stop_service,
    write_small_bag,
    write_small_map,
)

from paloc_server.client import Client


@pytest.fixture(scope="module")
def service(tmp_path_factory: pytest.TempPathFactory):  # type: ignore[no-untyped-def]
    root = tmp_path_factory.mktemp("badinput")
    svc, token = start_service(root, "sqlite")
    svc.token = token  # type: ignore[attr-defined]
    client = Client(svc.url, token)
    svc.seq = client.upload(write_small_bag(root / "s.bag"), "sequence")["resource_id"]  # type: ignore[attr-defined]
    svc.map = client.upload(write_small_map(root / "m.pcd"), "map")["resource_id"]  # type: ignore[attr-defined]
    yield svc
    stop_service(svc)


@pytest.fixture
def http(service: Service):  # type: ignore[no-untyped-def]
    with httpx.Client(base_url=service.url,
                      headers={"Authorization": f"Bearer {service.token}"}) as client:  # type: ignore[attr-defined]
        yield client


def assert_json_4xx(response: httpx.Response, status: int | None = None) -> dict:
    assert 400 <= response.status_code < 500, (response.status_code, response.text)
    if status is not None:
        assert response.status_code == status, response.text
    body = response.json()
    assert body["detail"]
    return body


def test_malformed_json(http: httpx.Client) -> None:
    response = http.post("/api/v1/runs", content=b'{"sequence_id": 1,',
                         headers={"Content-Type": "application/json"})
    assert_json_4xx(response, 422)
    assert_json_4xx(http.post("/api/v1/runs", json=["not", "an", "object"]), 422)
    assert_json_4xx(http.post("/api/v1/runs", json={"sequence_id": "x", "map_id": 1}), 422)
    assert_json_4xx(http.post("/api/v1/auth/login", content=b"\xff\xfe"), 422)


def test_unknown_and_out_of_range_ids(http: httpx.Client) -> None:
    for path in ("/runs/999999", "/sequences/999999", "/maps/999999", "/evaluations/999999",
                 "/uploads/doesnotexist", "/runs/999999/logs", "/runs/999999/evaluations",
                 "/sequences/999999/leaderboard", "/runs/999999/artifacts/trajectory_tum"):
        assert_json_4xx(http.get(f"/api/v1{path}"), 404)
    for path in ("/runs/0", "/runs/-1", f"/runs/{2**40}", "/runs/abc", "/sequences/1e3"):
        assert_json_4xx(http.get(f"/api/v1{path}"), 422)
    assert_json_4xx(http.post("/api/v1/runs/999999/cancel"), 404)
    assert_json_4xx(http.delete("/api/v1/tokens/999999"), 404)
    assert_json_4xx(http.get("/api/v1/no/such/endpoint"), 404)


def test_run_requests_are_validated_before_queueing(service: Service,
                                                    http: httpx.Client) -> None:
    seq, pmap = service.seq, service.map  # type: ignore[attr-defined]
    body = assert_json_4xx(http.post("/api/v1/runs", json={"sequence_id": seq, "map_id": pmap,
                                                           "preset": "no-such-lidar"}), 422)
    assert "preset" in body["detail"]
    body = assert_json_4xx(http.post("/api/v1/runs", json={
        "sequence_id": seq, "map_id": pmap, "overrides": {"odometry": {"bogus": 1}}}), 422)
    assert "odometry" in body["detail"]
    assert_json_4xx(http.post("/api/v1/runs", json={
        "sequence_id": seq, "map_id": pmap, "initial_pose": [0, 0, 0, 0, 0, 0, 1, 0]}), 422)
    assert_json_4xx(http.post("/api/v1/runs", json={"sequence_id": seq, "map_id": 999999}),
                    404)
    assert http.get("/api/v1/runs").json() == []  # nothing was queued


def test_evaluation_needs_ground_truth(service: Service, http: httpx.Client,
                                       tmp_path: Path) -> None:
    run = http.post("/api/v1/runs", json={"sequence_id": service.seq,  # type: ignore[attr-defined]
                                          "map_id": service.map}).json()  # type: ignore[attr-defined]
    tum = tmp_path / "est.tum"
    tum.write_text("1.0 0 0 0 0 0 0 1\n")
    response = http.post(f"/api/v1/runs/{run['id']}/evaluations",
                         files={"trajectory": ("est.tum", tum.read_bytes())})
    assert_json_4xx(response, 409)
    response = http.post(f"/api/v1/runs/{run['id']}/evaluations",
                         files={"trajectory": ("est.tum", tum.read_bytes())},
                         data={"params": "{not json"})
    assert_json_4xx(response, 422)
    assert_json_4xx(http.post(f"/api/v1/runs/{run['id']}/evaluations"), 422)
    http.post(f"/api/v1/runs/{run['id']}/cancel")


def test_compare_needs_two_runs(http: httpx.Client) -> None:
    assert_json_4xx(http.get("/api/v1/runs/compare", params={"ids": [1]}), 422)
    assert_json_4xx(http.get("/api/v1/runs/compare", params={"ids": [999998, 999999]}), 404)


@pytest.mark.slow
def test_schemathesis_finds_no_server_error(service: Service, tmp_path: Path) -> None:
    """Property-based requests against every operation; fails on any 5xx response."""
    # (the fixture uploaded a sequence and a map, so id 1 exists for the id-taking routes)
    # the event stream runs until the client leaves; its `timeout` parameter bounds it here
    (tmp_path / "schemathesis.toml").write_text(
        '[[operations]]\ninclude-path = "/api/v1/runs/events"\n'
        'parameters = { "query.timeout" = 1 }\n')
    result = subprocess.run(
        [sys.executable, "-m", "schemathesis.cli", "run", f"{service.url}/openapi.json",
         "--checks", "not_a_server_error", "--max-examples", "15", "--workers", "1",
         "--generation-deterministic", "--request-timeout", "20",
         "--generation-with-security-parameters", "false",
         # revoking token 1 would revoke the fuzzer's own token: tested in test_server_auth
         "--exclude-path-regex", r"/tokens/\{token_id\}$",
         "-H", f"Authorization: Bearer {service.token}"],  # type: ignore[attr-defined]
        capture_output=True, text=True, timeout=600, cwd=tmp_path)
    assert result.returncode == 0, result.stdout[-6000:] + result.stderr[-2000:]
