"""The 3D viewer for the web UI: viser's prebuilt client at ``/viewer/``, each run's recorded
scene behind a short-lived signed URL, and the stored SLAM trajectory of an evaluation.

viser's client loads ``?playbackPath=`` with a plain ``fetch()`` (no Authorization header), so
the signed URL carries its own proof: ``/scenes/{run}/scene.viser?expires=T&sig=HMAC(run:T)``.
An authenticated ``GET /api/v1/runs/{id}/viewer`` hands one out. The HMAC key is a random file
on the storage root, so every API process sharing that root accepts the same links.
"""

from __future__ import annotations

import hashlib
import hmac
import logging
import os
import secrets
import time
from datetime import UTC, datetime, timedelta
from pathlib import Path as FsPath
from typing import Annotated
from urllib.parse import quote

from fastapi import APIRouter, FastAPI, HTTPException, Path, Query, Request
from fastapi.responses import FileResponse, RedirectResponse
from fastapi.staticfiles import StaticFiles
from pydantic import BaseModel

from paloc_server import crud
from paloc_server.api.deps import DB, CurrentUser, StorageDep
from paloc_server.benchmark.hidden import guard_truth, hidden_since, visible_evaluation
from paloc_server.core.storage import Storage
from paloc_server.models import Artifact, Run

log = logging.getLogger("paloc_server")
SCENE_KIND = "viewer_scene"
LINK_SECONDS = 15 * 60  # the client fetches the scene once, right after the link is opened
Id = Path(ge=1, le=2**31 - 1)

router = APIRouter(tags=["viewer"])  # under /api/v1, needs a token
public = APIRouter(tags=["viewer"], include_in_schema=True)  # the signature is the credential


class ViewerLink(BaseModel):
    scene_url: str
    viewer_url: str
    expires: int


def signing_key(storage: Storage) -> bytes:
    """The shared HMAC key, created once (exclusively, so racing processes agree)."""
    path = storage.root / "viewer.key"
    try:
        fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o600)
    except FileExistsError:
        return path.read_bytes()
    with os.fdopen(fd, "wb") as handle:
        handle.write(secrets.token_bytes(32))
    return path.read_bytes()


def sign(key: bytes, run_id: int, expires: int) -> str:
    return hmac.new(key, f"scene:{run_id}:{expires}".encode(), hashlib.sha256).hexdigest()


def signed_scene_url(key: bytes, run_id: int, now: float | None = None) -> tuple[str, int]:
    expires = int(now if now is not None else time.time()) + LINK_SECONDS
    return (
        f"/scenes/{run_id}/scene.viser?expires={expires}&sig={sign(key, run_id, expires)}",
        expires,
    )


def check_signature(key: bytes, run_id: int, expires: int, sig: str) -> None:
    if not hmac.compare_digest(sign(key, run_id, expires).encode(), sig.encode()):
        raise HTTPException(403, "invalid scene link signature")
    if expires < time.time():
        raise HTTPException(403, "scene link expired; open the viewer again from the run page")


def check_not_hidden_since(db: DB, run_id: int, expires: int) -> None:
    """A link handed out before the run became a hidden benchmark ground truth may have gone
    to a member; since then links go only to those who may see it (``viewer_link``)."""
    since = hidden_since(db, run_id)
    issued = datetime.fromtimestamp(expires - LINK_SECONDS, UTC).replace(tzinfo=None)
    if since is not None and issued < since - timedelta(seconds=1):
        raise HTTPException(
            403,
            "this scene link predates the run becoming a hidden benchmark ground truth; "
            "open the viewer again from the run page",
        )


def _scene(db: DB, run_id: int) -> Artifact:
    artifact = crud.artifact_of(db, run_id, SCENE_KIND)
    if artifact is None:
        raise HTTPException(404, f"run {run_id} has no recorded 3D scene")
    return artifact


@router.get(
    "/runs/{ident}/viewer",
    response_model=ViewerLink,
    summary="A short-lived link that opens the run's recorded scene in the 3D viewer",
)
def viewer_link(db: DB, user: CurrentUser, storage: StorageDep, ident: int = Id) -> ViewerLink:
    guard_truth(db, user, crud.get_visible(db, Run, ident, user))
    _scene(db, ident)
    url, expires = signed_scene_url(signing_key(storage), ident)
    return ViewerLink(
        scene_url=url, expires=expires, viewer_url=f"/viewer/?playbackPath={quote(url, safe='/')}"
    )


@router.get(
    "/evaluations/{ident}/trajectory",
    response_class=FileResponse,
    summary="The SLAM trajectory file that was scored",
)
def evaluation_trajectory(
    db: DB, user: CurrentUser, storage: StorageDep, ident: int = Id
) -> FileResponse:
    evaluation = visible_evaluation(db, user, ident)
    path: FsPath = storage.path(evaluation.trajectory_key)
    return FileResponse(path, media_type="text/plain", filename=f"evaluation-{ident}{path.suffix}")


@public.get(
    "/scenes/{ident}/scene.viser",
    response_class=FileResponse,
    summary="A run's recorded scene, for the viewer (signed link from /runs/{id}/viewer)",
)
def scene_file(
    db: DB,
    storage: StorageDep,
    expires: Annotated[int, Query(ge=0, le=2**63 - 1)],
    sig: Annotated[str, Query(pattern="^[0-9a-f]{64}$")],
    ident: int = Id,
) -> FileResponse:
    check_signature(signing_key(storage), ident, expires, sig)
    check_not_hidden_since(db, ident, expires)
    artifact = _scene(db, ident)
    return FileResponse(
        storage.path(artifact.storage_key),
        media_type="application/octet-stream",
        headers={"Cache-Control": "private, max-age=900"},
    )


@public.get("/viewer", include_in_schema=False)
def viewer_without_slash(request: Request) -> RedirectResponse:
    """``/viewer`` (a hand-typed or trimmed link) to the client at ``/viewer/``, query kept."""
    query = request.url.query
    return RedirectResponse("/viewer/" + (f"?{query}" if query else ""), status_code=307)


def install(app: FastAPI) -> None:
    """Mount viser's client at ``/viewer`` and the signed scene route (before the web UI)."""
    from paloc.errors import PalocError
    from paloc.viewer.client import client_dir

    app.include_router(public)
    try:
        app.mount("/viewer", StaticFiles(directory=client_dir(), html=True), name="viewer")
    except PalocError as error:  # the API works without it; the run page says so on click
        log.warning("3D viewer not served: %s", error)
