"""Auth over HTTP: every non-public route of the OpenAPI document answers 401 without a
token, tokens are stored hashed and can be revoked, members cannot see or change each
other's resources unless shared, and only admins manage users."""

from __future__ import annotations

import re
from pathlib import Path

import httpx
import pytest

from helpers.service import (
    Service,
    start_service,
    stop_service,
    write_small_bag,
    write_small_map,
)
from paloc_server.client import Client, ServiceError

PUBLIC = {("/healthz", "get"), ("/readyz", "get"), ("/api/v1/auth/login", "post")}
# an HMAC-signed link is the credential
SIGNED = {
    ("/scenes/{ident}/scene.viser", "get"),
    ("/scenes/{ident}/live.viser", "get"),
    ("/scenes/{ident}/live.json", "get"),
}


@pytest.fixture(scope="module")
def service(tmp_path_factory: pytest.TempPathFactory):  # type: ignore[no-untyped-def]
    svc, token = start_service(
        tmp_path_factory.mktemp("auth"), "sqlite", PALOC_SIGN_IN_FAILURES_PER_ADDRESS="1000"
    )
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
                forged = httpx.request(
                    method.upper(),
                    service.url + concrete,
                    params={"expires": 9999999999, "sig": "0" * 64},
                )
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
    bad = httpx.post(
        f"{service.url}/api/v1/auth/login", json={"username": "dora", "password": "wrong password"}
    )
    assert bad.status_code == 401
    good = httpx.post(
        f"{service.url}/api/v1/auth/login", json={"username": "dora", "password": "correct horse"}
    ).json()
    assert Client(service.url, good["token"]).get("/users/me")["username"] == "dora"


def test_members_are_isolated_until_shared(service: Service, tmp_path: Path) -> None:
    alice = Client(service.url, service.create_user("alice"))
    bob = Client(service.url, service.create_user("bob"))
    seq = alice.upload(write_small_bag(tmp_path / "a.bag"), "sequence")["resource_id"]
    pmap = alice.upload(write_small_map(tmp_path / "a.pcd"), "map")["resource_id"]
    run = alice.create_run(seq, pmap)["id"]
    for path in (
        f"/sequences/{seq}",
        f"/maps/{pmap}",
        f"/runs/{run}",
        f"/runs/{run}/logs",
        f"/sequences/{seq}/leaderboard",
        f"/runs/{run}/evaluations",
    ):
        response = bob.http.get(f"/api/v1{path}")
        assert response.status_code in (403, 404), (path, response.status_code)
    assert bob.get("/sequences") == [] and bob.get("/runs") == []
    assert bob.http.post(f"/api/v1/runs/{run}/cancel").status_code in (403, 404)
    assert (
        bob.http.post("/api/v1/runs", json={"sequence_id": seq, "map_id": pmap}).status_code == 404
    )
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


def sign_in(url: str, username: str, password: str) -> httpx.Response:
    return httpx.post(f"{url}/api/v1/auth/login", json={"username": username, "password": password})


def test_failed_sign_ins_lock_the_user_with_retry_after(service: Service) -> None:
    admin = Client(service.url, service.token)  # type: ignore[attr-defined]
    admin.post("/users", json={"username": "erin", "password": "erin's password"})
    for _ in range(5):  # PALOC_SIGN_IN_FAILURES_PER_USER
        assert sign_in(service.url, "erin", "guess").status_code == 401
    locked = sign_in(service.url, "erin", "erin's password")  # even the right one, for now
    assert locked.status_code == 429 and locked.json()["detail"]
    assert 0 < int(locked.headers["Retry-After"]) <= 300
    assert sign_in(service.url, "dora", "correct horse").status_code in (200, 401)


def test_unknown_users_cost_as_much_as_known_ones(service: Service) -> None:
    import time

    admin = Client(service.url, service.token)  # type: ignore[attr-defined]
    admin.post("/users", json={"username": "fay", "password": "fay's password"})

    def seconds(username: str) -> float:
        started = time.perf_counter()
        assert sign_in(service.url, username, "wrong").status_code == 401
        return time.perf_counter() - started

    known = sorted(seconds("fay") for _ in range(3))[1]  # medians of 3, under the user limit
    unknown = sorted(seconds(f"nobody{i}") for i in range(3))[1]
    assert 0.5 < unknown / known < 2.0, (known, unknown)


def test_sign_in_tokens_are_rotated_not_accumulated(service: Service) -> None:
    admin = Client(service.url, service.token)  # type: ignore[attr-defined]
    admin.post("/users", json={"username": "gus", "password": "gus's password"})
    tokens = [sign_in(service.url, "gus", "gus's password").json()["token"] for _ in range(12)]
    gus = Client(service.url, tokens[-1])
    listed = gus.get("/tokens")
    assert len(listed) == 10  # PALOC_MAX_SIGN_IN_TOKENS: the two oldest are gone
    assert all(t["sign_in"] and t["expires_at"] for t in listed)
    assert Client(service.url, tokens[0]).http.get("/api/v1/users/me").status_code == 401
    assert Client(service.url, tokens[2]).http.get("/api/v1/users/me").status_code == 200


def test_admin_revokes_a_users_tokens(service: Service) -> None:
    admin = Client(service.url, service.token)  # type: ignore[attr-defined]
    hal = Client(service.url, service.create_user("hal"))
    extra = hal.post("/tokens", json={"name": "ci", "expires_days": 2})
    assert extra["expires_at"]
    other = Client(service.url, extra["token"])
    me = hal.get("/users/me")
    assert {t["name"] for t in admin.get(f"/users/{me['id']}/tokens")} == {"cli", "ci"}
    assert hal.http.delete(f"/api/v1/users/{me['id']}/tokens").status_code == 403
    assert admin.http.delete(f"/api/v1/users/{me['id']}/tokens").status_code == 204
    for client in (hal, other):
        assert client.http.get("/api/v1/users/me").status_code == 401
    assert admin.http.delete("/api/v1/users/999999/tokens").status_code == 404


def test_address_limit_and_token_expiry(tmp_path: Path) -> None:
    import time

    svc, token = start_service(
        tmp_path,
        "sqlite",
        PALOC_SIGN_IN_FAILURES_PER_ADDRESS="3",
        PALOC_SIGN_IN_WINDOW_SECONDS="2",
        PALOC_SIGN_IN_TOKEN_HOURS=str(2 / 3600),
    )
    try:
        Client(svc.url, token).post("/users", json={"username": "ivy", "password": "ivy's pw1"})
        for i in range(3):  # three different names from one address
            assert sign_in(svc.url, f"someone{i}", "guess").status_code == 401
        blocked = sign_in(svc.url, "ivy", "ivy's pw1")
        assert blocked.status_code == 429 and "address" in blocked.json()["detail"]
        time.sleep(2.2)  # the window moves on
        fresh = sign_in(svc.url, "ivy", "ivy's pw1")
        assert fresh.status_code == 200, fresh.text
        ivy = Client(svc.url, fresh.json()["token"])
        assert ivy.http.get("/api/v1/users/me").status_code == 200
        time.sleep(2.2)  # PALOC_SIGN_IN_TOKEN_HOURS is 2 s here
        expired = ivy.http.get("/api/v1/users/me")
        assert expired.status_code == 401 and "expired" in expired.json()["detail"]
    finally:
        stop_service(svc)
