"""The run event stream over HTTP against real uvicorn and worker processes: a queued run's
status arrives with increasing progress through to its final state, the stream needs a
token (header or ``?token=``), and another member's run never appears in it."""

from __future__ import annotations

import json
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
from paloc_server.client import Client

FINAL = ("succeeded", "failed", "cancelled")


@pytest.fixture(scope="module")
def service(tmp_path_factory: pytest.TempPathFactory):  # type: ignore[no-untyped-def]
    root = tmp_path_factory.mktemp("events")
    svc, _ = start_service(
        root,
        "sqlite",
        PALOC_ENGINE="helpers.service:paced_engine",
        PALOC_TEST_JOURNAL=str(root / "journal"),
        PALOC_TEST_FRAMES="16",
        PALOC_TEST_FRAME_S="0.25",
    )
    svc.start_worker()
    yield svc
    stop_service(svc)


def member(service: Service, name: str, tmp_path: Path) -> tuple[Client, str, int, int]:
    token = service.create_user(name)
    client = Client(service.url, token)
    seq = client.upload(write_small_bag(tmp_path / f"{name}.bag"), "sequence")["resource_id"]
    pmap = client.upload(write_small_map(tmp_path / f"{name}.pcd"), "map")["resource_id"]
    return client, token, seq, pmap


def events(
    service: Service, params: dict, until_final: int | None = None, seconds: float = 90
) -> list[dict]:
    """The ``run`` events of one stream, until run ``until_final`` is final or it ends."""
    received = []
    with httpx.stream(
        "GET",
        f"{service.url}/api/v1/runs/events",
        params={**params, "timeout": seconds},
        timeout=30,
    ) as response:
        assert response.status_code == 200, response.read()
        assert response.headers["content-type"].startswith("text/event-stream")
        kind = None
        for line in response.iter_lines():
            if line.startswith("event: "):
                kind = line[7:]
            elif line.startswith("data: ") and kind == "run":
                received.append(json.loads(line[6:]))
                if received[-1]["id"] == until_final and received[-1]["state"] in FINAL:
                    break
    return received


def test_stream_needs_a_token(service: Service) -> None:
    url = f"{service.url}/api/v1/runs/events"
    for params in ({}, {"token": "paloc_not-a-real-token"}):
        response = httpx.get(url, params={**params, "timeout": 1})
        assert response.status_code == 401, response.text
        assert response.json()["detail"]


def test_progress_through_to_the_final_state_and_only_own_runs(
    service: Service, tmp_path: Path
) -> None:
    alice, alice_token, seq, pmap = member(service, "alice", tmp_path)
    bob, bob_token, bob_seq, bob_map = member(service, "bob", tmp_path)
    bobs = bob.create_run(bob_seq, bob_map)["id"]
    run = alice.create_run(seq, pmap)["id"]
    seen = events(service, {"token": alice_token}, until_final=run)
    assert bobs not in {e["id"] for e in seen}
    mine = [e for e in seen if e["id"] == run]
    assert mine[0]["state"] in ("queued", "running") and mine[-1]["state"] == "succeeded"
    assert mine[-1] == alice.run(run)  # the same JSON as GET /runs/{id}
    frames = [e["progress"].get("frames_done") for e in mine if e["state"] == "running"]
    frames = [f for f in frames if f is not None]
    assert len(set(frames)) >= 2 and frames == sorted(frames), frames
    # bob's stream filtered to alice's run stays empty; his own run does arrive
    assert events(service, {"token": bob_token, "run_id": run}, seconds=2) == []
    assert bobs in {e["id"] for e in events(service, {"token": bob_token}, seconds=2)}
    # the header works too, as for every other route
    with_header = httpx.get(
        f"{service.url}/api/v1/runs/events",
        params={"timeout": 0.5},
        headers={"Authorization": f"Bearer {alice_token}"},
    )
    assert with_header.status_code == 200 and f'"id":{run},' in with_header.text
