"""Auth over HTTP: every non-public route of the OpenAPI document answers 401 without a
token, tokens are stored hashed and can be revoked, members cannot see or change each
other's resources unless shared, and only admins manage users."""

from __future__ import annotations

import re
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

from paloc_server.client import Client, ServiceError

PUBLIC = {("/healthz", "get"), ("/readyz", "get"), ("/api/v1/auth/login", "post")}
SIGNED = {("/scenes/{ident}/scene.viser", "get")}  # an HMAC-signed link is the credential


@pytest.fixture(scope="module")
def service(tmp_path_factory: pytest.TempPathFactory):  # type: ignore[no-untyped-def]
    svc, token = start_service(tmp_path_factory.mktemp("auth"), "sqlite")
    svc.token = token  # type: ignore[attr-defined]
    yield svc
    stop_service(svc)


def test_every_protected_route_needs_a_token(service: Service) -> None:
    spec = httpx.get(f"{service.url}/openapi.json").json()
    checked = 0
    for path, operations in spec["paths"].items():
        concrete = re.sub(r"\{[^}]+\}", "1", path)
        for method in operations:
            if (path, method) in PUBLIC:
                continue
            if (path, method) in SIGNED:
                forged = httpx.request(method.upper(), service.url + concrete,
                                       params={"expires": 9999999999, "sig": "0" * 64})
                assert forged.status_code in (403, 404), (path, forged.status_code)
                continue
            for headers in ({}, {"Authorization": "Bearer paloc_not-a-real-token"}):
                response = httpx.request(method.upper(), service.url + concrete, headers=headers)
                assert response.status_code == 401, (method, path, headers, response.text)
                if method != "head":
                    assert response.json()["detail"]
            checked += 1
    assert checked >= 20
    assert httpx.get(f"{service.url}/healthz").status_code == 200


def test_tokens_are_hashed_and_revocable(service: Service) -> None:
    token = service.create_user("carol")
    client = Client(service.url, token)
    new = client.post("/tokens", json={"name": "ci"})
    assert new["token"].startswith("paloc_")
    import sqlite3

    db = sqlite3.connect(service.root / "data" / "paloc.db")
    stored = [row[0] for row in db.execute("SELECT token_hash FROM api_tokens")]
    db.close()
    assert new["token"] not in stored and token not in stored
    ci = Client(service.url, new["token"])
    assert ci.get("/users/me")["username"] == "carol"
    assert client.http.delete(f"/api/v1/tokens/{new['id']}").status_code == 204
    with pytest.raises(ServiceError) as caught:
        ci.get("/users/me")
    assert caught.value.status == 401


def test_password_sign_in(service: Service) -> None:
    admin = Client(service.url, service.token)  # type: ignore[attr-defined]
    admin.post("/users", json={"username": "dora", "password": "correct horse"})
    bad = httpx.post(f"{service.url}/api/v1/auth/login",
                     json={"username": "dora", "password": "wrong password"})
    assert bad.status_code == 401
    good = httpx.post(f"{service.url}/api/v1/auth/login",
                      json={"username": "dora", "password": "correct horse"}).json()
    assert Client(service.url, good["token"]).get("/users/me")["username"] == "dora"


def test_members_are_isolated_until_shared(service: Service, tmp_path: Path) -> None:
    alice = Client(service.url, service.create_user("alice"))
    bob = Client(service.url, service.create_user("bob"))
    seq = alice.upload(write_small_bag(tmp_path / "a.bag"), "sequence")["resource_id"]
    pmap = alice.upload(write_small_map(tmp_path / "a.pcd"), "map")["resource_id"]
    run = alice.create_run(seq, pmap)["id"]
    for path in (f"/sequences/{seq}", f"/maps/{pmap}", f"/runs/{run}", f"/runs/{run}/logs",
                 f"/sequences/{seq}/leaderboard", f"/runs/{run}/evaluations"):
        response = bob.http.get(f"/api/v1{path}")
        assert response.status_code in (403, 404), (path, response.status_code)
    assert bob.get("/sequences") == [] and bob.get("/runs") == []
    assert bob.http.post(f"/api/v1/runs/{run}/cancel").status_code in (403, 404)
    assert bob.http.post("/api/v1/runs", json={"sequence_id": seq, "map_id": pmap}
                         ).status_code == 404
    uploads = alice.get("/uploads")
    assert bob.http.get(f"/api/v1/uploads/{uploads[0]['id']}").status_code == 404
    assert bob.http.post("/api/v1/users", json={"username": "eve"}).status_code == 403
    assert bob.http.get("/api/v1/users").status_code == 403
    # sharing gives read access, not write access
    alice.post(f"/sequences/{seq}/shares", json={"username": "bob"})
    alice.post(f"/runs/{run}/shares", json={"username": "bob"})
    assert bob.get(f"/sequences/{seq}")["id"] == seq
    assert [s["id"] for s in bob.get("/sequences")] == [seq]
    assert bob.http.delete(f"/api/v1/sequences/{seq}").status_code == 403
    assert bob.get(f"/runs/{run}")["id"] == run
    assert bob.http.post(f"/api/v1/runs/{run}/cancel").status_code == 403
    assert bob.http.get(f"/api/v1/maps/{pmap}").status_code == 404
    admin = Client(service.url, service.token)  # type: ignore[attr-defined]
    assert admin.get(f"/runs/{run}")["owner_id"] == alice.get("/users/me")["id"]
