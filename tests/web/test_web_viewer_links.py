"""The 3D viewer's routes without a browser: viser's client at ``/viewer/``, and scene links
signed with a key on the storage root (accepted by every API process that shares the root,
refused when tampered with or expired)."""

from __future__ import annotations

import stat
import time
from collections.abc import Iterator
from pathlib import Path

import pytest
from fastapi import HTTPException
from fastapi.testclient import TestClient

from paloc_server.api.routes.viewer import (
    LINK_SECONDS,
    LIVE_SECONDS,
    check_signature,
    sign,
    signed_live_query,
    signed_scene_url,
    signing_key,
)
from paloc_server.app import create_app
from paloc_server.core.config import Settings
from paloc_server.core.storage import Storage


@pytest.fixture
def client(tmp_path: Path) -> Iterator[TestClient]:
    with TestClient(create_app(Settings(data_dir=tmp_path / "data"))) as client:
        yield client


def test_key_is_created_once_private_and_shared(tmp_path: Path) -> None:
    first = signing_key(Storage(tmp_path / "storage"))
    again = signing_key(Storage(tmp_path / "storage"))  # another API process, same root
    assert first == again and len(first) == 32
    assert stat.S_IMODE((tmp_path / "storage" / "viewer.key").stat().st_mode) == 0o600
    assert signing_key(Storage(tmp_path / "other")) != first


def test_signed_links_expire_and_name_their_run(tmp_path: Path) -> None:
    key = signing_key(Storage(tmp_path))
    url, expires = signed_scene_url(key, 7)
    assert url.startswith("/scenes/7/scene.viser?") and expires - time.time() <= LINK_SECONDS
    check_signature(key, 7, expires, sign(key, 7, expires))
    for run, when, why in (
        (8, expires, "signature"),
        (7, expires + 1, "signature"),
        (7, int(time.time()) - 1, "expired"),
    ):
        sig = sign(key, 7, when) if why == "expired" else sign(key, 7, expires)
        with pytest.raises(HTTPException, match=why) as info:
            check_signature(key, run, when, sig)
        assert info.value.status_code == 403


def test_live_links_are_signed_for_their_own_purpose(client: TestClient, tmp_path: Path) -> None:
    key = signing_key(Storage(tmp_path / "data" / "storage"))
    query, expires = signed_live_query(key, 5)
    assert expires - time.time() > LINK_SECONDS and expires - time.time() <= LIVE_SECONDS
    sig = query.split("sig=")[1]
    check_signature(key, 5, expires, sig, "live")
    with pytest.raises(HTTPException, match="signature"):  # not a scene link
        check_signature(key, 5, expires, sig)
    scene_url, scene_expires = signed_scene_url(key, 5)
    scene_sig = scene_url.split("sig=")[1]
    as_live = client.get(f"/scenes/5/live.json?expires={scene_expires}&sig={scene_sig}")
    assert as_live.status_code == 403  # a scene link does not open the live state
    gone = client.get(f"/scenes/5/live.json?{query}")  # a valid link to a run that is gone
    assert gone.status_code == 404
    assert client.get("/scenes/5/live.viser").status_code == 422  # no signature at all


def test_viewer_client_and_scene_route(client: TestClient, tmp_path: Path) -> None:
    page = client.get("/viewer/")
    assert page.status_code == 200 and "<html" in page.text.lower()
    bare = client.get("/viewer?playbackPath=/scenes/1/scene.viser", follow_redirects=False)
    assert bare.status_code == 307
    assert bare.headers["location"] == "/viewer/?playbackPath=/scenes/1/scene.viser"
    assert client.get("/viewer").text == page.text  # followed: the same client page
    assert client.get("/api/v1/runs/1/viewer").status_code == 401  # the link needs a token
    assert client.get("/scenes/1/scene.viser").status_code == 422  # no signature at all
    key = signing_key(Storage(tmp_path / "data" / "storage"))
    url, _ = signed_scene_url(key, 1)
    missing = client.get(url)  # a valid link to a run without a recorded scene
    assert missing.status_code == 404 and "no recorded 3D scene" in missing.json()["detail"]
    forged = url[:-1] + ("0" if url[-1] != "0" else "1")
    assert client.get(forged).status_code == 403
    assert client.get(url.replace("sig=", "sig=0")).status_code == 422  # not a sha256 hex
    with pytest.raises(HTTPException):  # non-ASCII input is refused, not a TypeError
        check_signature(key, 1, 2**40, "\u00e9" * 64)
