"""tus 1.0.0 endpoints for sequence and map uploads (see docs/api.md, "Uploads")."""

from __future__ import annotations

import asyncio
import uuid
from typing import Annotated

from fastapi import APIRouter, Header, HTTPException, Request, Response
from fastapi.concurrency import run_in_threadpool
from starlette.requests import ClientDisconnect

from paloc_server import crud
from paloc_server.api.deps import DB, CurrentUser, SettingsDep, StorageDep
from paloc_server.filenames import clean_filename, clean_label
from paloc_server.models import Upload
from paloc_server.schemas import UploadOut
from paloc_server.services import uploads as tus
from paloc_server.services.validate_child import Limits

router = APIRouter(prefix="/uploads", tags=["uploads"])
_locks: dict[str, asyncio.Lock] = {}
TUS_HEADERS = {"Tus-Resumable": tus.TUS_VERSION}


def _require_tus(version: str | None) -> None:
    if version != tus.TUS_VERSION:
        raise HTTPException(
            412,
            f"Tus-Resumable must be {tus.TUS_VERSION}",
            headers={"Tus-Version": tus.TUS_VERSION},
        )


def _own_upload(db: DB, upload_id: str, user: CurrentUser) -> Upload:
    upload = db.get(Upload, upload_id)
    if upload is None or (upload.owner_id != user.id and user.role != "admin"):
        raise HTTPException(404, f"upload {upload_id} not found")
    return upload


@router.options("", status_code=204, summary="tus capabilities")
def options(user: CurrentUser, settings: SettingsDep) -> Response:
    return Response(
        status_code=204,
        headers={
            **TUS_HEADERS,
            "Tus-Version": tus.TUS_VERSION,
            "Tus-Extension": tus.TUS_EXTENSIONS,
            "Tus-Max-Size": str(settings.max_upload_bytes),
            "Tus-Checksum-Algorithm": tus.CHECKSUM_ALGORITHMS,
        },
    )


@router.post(
    "",
    status_code=201,
    summary="Create an upload (tus creation)",
    responses={201: {"description": "Location header names the upload"}},
)
def create(
    request: Request,
    db: DB,
    user: CurrentUser,
    settings: SettingsDep,
    storage: StorageDep,
    upload_length: Annotated[int, Header(ge=0, le=2**62)],
    tus_resumable: Annotated[str | None, Header()] = None,
    upload_metadata: Annotated[str | None, Header()] = None,
) -> Response:
    _require_tus(tus_resumable)
    meta = tus.parse_metadata(upload_metadata)
    sha = meta.get("sha256") or None
    filename = clean_filename(meta.get("filename", ""))
    limit = (
        settings.max_small_upload_bytes
        if meta.get("kind") == "trajectory"
        else settings.max_upload_bytes
    )
    tus.validate_creation(meta.get("kind"), filename, upload_length, limit, sha)
    upload = Upload(
        id=uuid.uuid4().hex,
        owner_id=user.id,
        kind=meta["kind"],
        filename=filename,
        name=clean_label(meta.get("name", "")),
        length=upload_length,
        expected_sha256=sha.lower() if sha else None,
    )
    db.add(upload)
    db.commit()
    storage.upload_part(upload.id).touch()
    location = str(request.url_for("upload_status", upload_id=upload.id))
    return Response(
        status_code=201, headers={**TUS_HEADERS, "Location": location, "Upload-Offset": "0"}
    )


@router.head("/{upload_id}", summary="Current offset (tus)")
def head(upload_id: str, db: DB, user: CurrentUser, storage: StorageDep) -> Response:
    upload = _own_upload(db, upload_id, user)
    return Response(
        status_code=200,
        headers={
            **TUS_HEADERS,
            "Upload-Offset": str(tus.offset_of(storage, upload)),
            "Upload-Length": str(upload.length),
            "Cache-Control": "no-store",
        },
    )


@router.get(
    "/{upload_id}",
    response_model=UploadOut,
    name="upload_status",
    summary="Upload state, validation result and the created resource",
)
def status(upload_id: str, db: DB, user: CurrentUser, storage: StorageDep) -> UploadOut:
    upload = _own_upload(db, upload_id, user)
    out = UploadOut.model_validate(upload)
    out.offset = tus.offset_of(storage, upload)
    return out


@router.get("", response_model=list[UploadOut], summary="Your uploads")
def list_uploads(db: DB, user: CurrentUser, storage: StorageDep) -> list[UploadOut]:
    rows = crud.uploads_of(db, user=user)
    return [
        UploadOut.model_validate(u).model_copy(update={"offset": tus.offset_of(storage, u)})
        for u in rows
    ]


async def _receive(
    request: Request,
    storage: StorageDep,
    upload: Upload,
    offset: int,
    checksum: tuple[str, bytes] | None,
) -> int:
    """Stream the PATCH body onto the part file; returns the new offset."""
    writer = tus.ChunkWriter(storage.upload_part(upload.id), offset, upload.length, checksum)
    complete = False
    try:
        async for chunk in request.stream():
            if writer.add(chunk):
                await run_in_threadpool(writer.flush)
        complete = True
    except ClientDisconnect:
        pass  # keep what arrived; the client resumes from HEAD's offset
    finally:
        offset = await run_in_threadpool(writer.close, complete)
    return offset


@router.patch("/{upload_id}", status_code=204, summary="Append bytes (tus)")
async def patch(
    upload_id: str,
    request: Request,
    db: DB,
    user: CurrentUser,
    storage: StorageDep,
    settings: SettingsDep,
    upload_offset: Annotated[int, Header(ge=0, le=2**62)],
    content_type: Annotated[str | None, Header()] = None,
    tus_resumable: Annotated[str | None, Header()] = None,
    upload_checksum: Annotated[str | None, Header()] = None,
) -> Response:
    _require_tus(tus_resumable)
    if content_type != "application/offset+octet-stream":
        raise HTTPException(415, "Content-Type must be application/offset+octet-stream")
    checksum = tus.parse_checksum(upload_checksum)
    upload = _own_upload(db, upload_id, user)
    if upload.state != "uploading":
        raise HTTPException(409, f"upload is already {upload.state}")
    db.close()  # no connection or transaction is held while the body arrives or is validated
    lock = _locks.setdefault(upload_id, asyncio.Lock())
    if lock.locked():
        raise HTTPException(423, "another PATCH to this upload is in progress")
    try:
        async with lock:
            offset = await _receive(request, storage, upload, upload_offset, checksum)
            if offset == upload.length:
                # in a worker thread that waits for the validating child process: the event
                # loop and the database stay free for every other request meanwhile
                await run_in_threadpool(
                    tus.finalize,
                    request.app.state.sessionmaker,
                    storage,
                    upload.id,
                    Limits.from_settings(settings),
                    settings.upload_validator,
                )
    finally:
        _locks.pop(upload_id, None)
    return Response(status_code=204, headers={**TUS_HEADERS, "Upload-Offset": str(offset)})


@router.delete("/{upload_id}", status_code=204, summary="Abort an upload (tus termination)")
def terminate(
    upload_id: str,
    db: DB,
    user: CurrentUser,
    storage: StorageDep,
    tus_resumable: Annotated[str | None, Header()] = None,
) -> Response:
    _require_tus(tus_resumable)
    upload = _own_upload(db, upload_id, user)
    storage.upload_part(upload_id).unlink(missing_ok=True)
    if upload.state == "uploading":
        db.delete(upload)
        db.commit()
    return Response(status_code=204, headers=TUS_HEADERS)
