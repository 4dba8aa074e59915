"""The 3D viewer for the web UI: viser's prebuilt client at ``/viewer/``, each run's recorded
scene behind a short-lived signed URL, and the stored SLAM trajectory of an evaluation.

viser's client loads ``?playbackPath=`` with a plain ``fetch()`` (no Authorization header), so
the signed URL carries its own proof: ``/scenes/{run}/scene.viser?expires=T&sig=HMAC(run:T)``.
An authenticated ``GET /api/v1/runs/{id}/viewer`` hands one out. The HMAC key is a random file
on the storage root, so every API process sharing that root accepts the same links.

A run that is queued or running has no recorded scene yet: its link opens the live scene
(``/scenes/{run}/live.viser``, built on request from the prior map and the trajectory so far,
``paloc.viewer.live_scene``), whose script polls ``/scenes/{run}/live.json`` (the engine's
``live.json`` from the attempt's work directory, and the run's state) and grows the trajectory;
when the run has succeeded the answer carries a fresh link to the final scene. Live links are
signed for another purpose and last longer (a run can take hours).
"""

from __future__ import annotations

import hashlib
import hmac
import json
import logging
import os
import secrets
import time
from pathlib import Path as FsPath
from typing import Annotated
from urllib.parse import quote

from fastapi import APIRouter, FastAPI, HTTPException, Path, Query, Request
from fastapi.responses import FileResponse, RedirectResponse, Response
from fastapi.staticfiles import StaticFiles
from pydantic import BaseModel

from paloc.engine.live import live_tail
from paloc_server import crud
from paloc_server.api.deps import DB, CurrentUser, StorageDep
from paloc_server.benchmark.hidden import guard_truth, sees_truth, visible_evaluation
from paloc_server.core.storage import Storage
from paloc_server.models import Artifact, PriorMap, Run

log = logging.getLogger("paloc_server")
SCENE_KIND = "viewer_scene"
LINK_SECONDS = 15 * 60  # the client fetches the scene once, right after the link is opened
LIVE_SECONDS = 12 * 3600  # the live scene polls for as long as the run takes
LIVE_STATES = ("queued", "running")
Id = Path(ge=1, le=2**31 - 1)

router = APIRouter(tags=["viewer"])  # under /api/v1, needs a token
public = APIRouter(tags=["viewer"], include_in_schema=True)  # the signature is the credential


class ViewerLink(BaseModel):
    scene_url: str
    viewer_url: str
    expires: int
    live: bool = False  # the run is not finished: the link follows it as it is computed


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


def sign(key: bytes, run_id: int, expires: int, purpose: str = "scene", truth: bool = False) -> str:
    """The link's HMAC; ``truth``: issued to someone who may see the run even when it is a
    hidden benchmark ground truth (its owner, an admin), checked again when it is served."""
    scope = f"{purpose}+truth" if truth else purpose
    return hmac.new(key, f"{scope}:{run_id}:{expires}".encode(), hashlib.sha256).hexdigest()


def signed_scene_url(
    key: bytes, run_id: int, now: float | None = None, truth: bool = False
) -> tuple[str, int]:
    expires = int(now if now is not None else time.time()) + LINK_SECONDS
    sig = sign(key, run_id, expires, truth=truth)
    return f"/scenes/{run_id}/scene.viser?expires={expires}&sig={sig}", expires


def signed_live_query(
    key: bytes, run_id: int, now: float | None = None, truth: bool = False
) -> tuple[str, int]:
    """``expires=T&sig=...`` of a live link (the live scene and its polls share it)."""
    expires = int(now if now is not None else time.time()) + LIVE_SECONDS
    return f"expires={expires}&sig={sign(key, run_id, expires, 'live', truth)}", expires


def viewer_url(scene_url: str) -> str:
    return f"/viewer/?playbackPath={quote(scene_url, safe='/')}"


def check_signature(
    key: bytes, run_id: int, expires: int, sig: str, purpose: str = "scene"
) -> bool:
    """Refuse (403) a forged or expired link; True when it was issued with ``truth``."""
    given = sig.encode()
    truth = hmac.compare_digest(sign(key, run_id, expires, purpose, True).encode(), given)
    if not truth and not hmac.compare_digest(sign(key, run_id, expires, purpose).encode(), given):
        raise HTTPException(403, "invalid scene link signature")
    if expires < time.time():
        raise HTTPException(403, "scene link expired; open the viewer again from the run page")
    return truth


def check_not_hidden(db: DB, run_id: int, truth: bool) -> None:
    """Checked when the link is served, not when it was issued: a link that went to someone
    who may not see a hidden ground truth stops working the moment the run becomes one,
    however shortly before that it was handed out."""
    suite = None if truth else crud.hiding_suite(db, run_id=run_id)
    if suite is not None:
        raise HTTPException(
            403,
            f"run {run_id} is now the hidden ground truth of benchmark {suite!r}: this scene "
            "link no longer opens; open the viewer again from the run page",
        )


def _scene(db: DB, run_id: int) -> Artifact:
    artifact = crud.artifact_of(db, run_id=run_id, kind=SCENE_KIND)
    if artifact is None:
        raise HTTPException(404, f"run {run_id} has no recorded 3D scene")
    return artifact


@router.get(
    "/runs/{ident}/viewer",
    response_model=ViewerLink,
    summary="A short-lived link that opens the run's recorded scene in the 3D viewer",
)
def viewer_link(db: DB, user: CurrentUser, storage: StorageDep, ident: int = Id) -> ViewerLink:
    run = crud.get_visible(db, model=Run, ident=ident, user=user)
    guard_truth(db, user, run)
    truth = sees_truth(user, run)
    if run.state in LIVE_STATES:
        query, expires = signed_live_query(signing_key(storage), ident, truth=truth)
        url = f"/scenes/{ident}/live.viser?{query}"
        return ViewerLink(scene_url=url, expires=expires, viewer_url=viewer_url(url), live=True)
    _scene(db, ident)
    url, expires = signed_scene_url(signing_key(storage), ident, truth=truth)
    return ViewerLink(scene_url=url, expires=expires, viewer_url=viewer_url(url))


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
    check_not_hidden(db, ident, check_signature(signing_key(storage), ident, expires, sig))
    artifact = _scene(db, ident)
    return FileResponse(
        storage.path(artifact.storage_key),
        media_type="application/octet-stream",
        headers={"Cache-Control": "private, max-age=900"},
    )


Expires = Annotated[int, Query(ge=0, le=2**63 - 1)]
Signature = Annotated[str, Query(pattern="^[0-9a-f]{64}$")]
NO_STORE = {"Cache-Control": "no-store"}  # the live scene and its state change as the run goes


def _live_run(db: DB, storage: Storage, ident: int, expires: int, sig: str) -> tuple[Run, bool]:
    """The run of a live link, and whether the link was issued with ``truth``."""
    truth = check_signature(signing_key(storage), ident, expires, sig, "live")
    check_not_hidden(db, ident, truth)
    run = db.get(Run, ident)
    if run is None:
        raise HTTPException(404, f"run {ident} does not exist any more")
    return run, truth


def _live_text(storage: Storage, run: Run) -> str | None:
    """The engine's ``live.json`` of the run's current attempt, as written, or None."""
    from paloc.engine.live import LIVE_FILE, read_live_text

    if run.state != "running" or run.attempt < 1:
        return None
    return read_live_text(storage.work_dir(run.id, run.attempt) / "out" / LIVE_FILE)


@public.get(
    "/scenes/{ident}/live.viser",
    response_class=Response,
    summary="The scene of a queued or running run, which follows it (link from /runs/{id}/viewer)",
)
def live_scene(
    db: DB, storage: StorageDep, expires: Expires, sig: Signature, ident: int = Id
) -> Response:
    from paloc.io.map_loader import load_map
    from paloc.viewer.live_scene import live_recording
    from paloc_server.jobs.compute import SCENE_CEILING_M

    run, _ = _live_run(db, storage, ident, expires, sig)
    prior_map = db.get(PriorMap, run.map_id)
    points = load_map(storage.path(prior_map.storage_key)).points if prior_map else None
    data = live_recording(
        points,
        _parsed(_live_text(storage, run)),
        f"/scenes/{ident}/live.json?expires={expires}&sig={sig}",
        title=f"Live: run #{ident}",
        ceiling=SCENE_CEILING_M,
    )
    return Response(data, media_type="application/octet-stream", headers=NO_STORE)


@public.get(
    "/scenes/{ident}/live.json",
    summary="A running run's trajectory so far and state, polled by its live scene",
)
def live_state(
    db: DB,
    storage: StorageDep,
    expires: Expires,
    sig: Signature,
    ident: int = Id,
    after: Annotated[int | None, Query(ge=0, le=10_000_000)] = None,
    passes: Annotated[int | None, Query(alias="pass", ge=0, le=1000)] = None,
) -> Response:
    run, truth = _live_run(db, storage, ident, expires, sig)
    progress = run.progress or {}
    answer = {
        "state": run.state,
        "stage": progress.get("stage"),
        "frames_total": progress.get("frames_total"),
        "error": run.error,
        "viewer_url": None,
    }
    if run.state == "succeeded" and crud.artifact_of(db, run_id=ident, kind=SCENE_KIND) is not None:
        scene = signed_scene_url(signing_key(storage), ident, truth=truth)[0]
        answer["viewer_url"] = viewer_url(scene)
    # the live document as the engine wrote it, or from frame ``after`` on for a scene that has
    # drawn that many of pass ``pass`` (a 30-min run's whole document is ~0.7 MB a poll)
    text = _live_text(storage, run)
    if text is not None and after is not None and passes is not None:
        try:
            text = live_tail(text, after, passes)
        except (json.JSONDecodeError, AttributeError):  # being rewritten: the whole next time
            text = None
    body = json.dumps(answer)[:-1] + ', "live": ' + (text or "null") + "}"
    return Response(body, media_type="application/json", headers=NO_STORE)


def _parsed(text: str | None) -> dict | None:
    try:
        return json.loads(text) if text is not None else None
    except json.JSONDecodeError:  # the scene is built without the frames so far
        return None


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
