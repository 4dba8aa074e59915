"""Sequences and prior maps: the same listing, detail, download, sharing and deletion routes
for both. They are created through ``/uploads``; this module reads, shares and deletes them.
"""

from __future__ import annotations

from fastapi import APIRouter, HTTPException, Path
from fastapi.responses import FileResponse

from paloc_server import crud
from paloc_server.api.deps import DB, CurrentUser, StorageDep
from paloc_server.models import PriorMap, Sequence
from paloc_server.schemas import ResourceOut, ShareCreate, ShareOut

Id = Path(ge=1, le=2**31 - 1)


def resource_router(model: type[Sequence] | type[PriorMap], prefix: str, tag: str) -> APIRouter:
    router = APIRouter(prefix=prefix, tags=[tag])

    @router.get("", response_model=list[ResourceOut], summary=f"List {tag}")
    def list_all(db: DB, user: CurrentUser) -> list[Sequence | PriorMap]:
        return crud.resources_of(db, model=model, user=user)

    @router.get("/{ident}", response_model=ResourceOut, summary=f"One of {tag}")
    def get_one(db: DB, user: CurrentUser, ident: int = Id) -> Sequence | PriorMap:
        return crud.get_visible(db, model=model, ident=ident, user=user)

    @router.get(
        "/{ident}/file",
        response_class=FileResponse,
        summary=f"Download the stored file of one of {tag} (owner, shares, admin)",
    )
    def download(db: DB, user: CurrentUser, storage: StorageDep, ident: int = Id) -> FileResponse:
        obj = crud.get_visible(db, model=model, ident=ident, user=user)
        return FileResponse(
            storage.path(obj.storage_key),
            filename=obj.filename,
            media_type="application/octet-stream",
            headers={"X-Sha256": obj.sha256},
        )

    @router.delete("/{ident}", status_code=204, summary=f"Delete one of {tag} (no runs)")
    def delete_one(db: DB, user: CurrentUser, ident: int = Id) -> None:
        obj = crud.get_owned(db, model=model, ident=ident, user=user)
        if crud.used_by_runs(db, model=model, ident=ident):
            raise HTTPException(409, f"{tag} {ident} is used by runs")
        db.delete(obj)
        db.commit()

    @router.post(
        "/{ident}/shares",
        response_model=ShareOut,
        status_code=201,
        summary="Share read access with another user",
    )
    def share(body: ShareCreate, db: DB, user: CurrentUser, ident: int = Id) -> ShareOut:
        row = crud.share(db, model=model, ident=ident, owner=user, username=body.username)
        db.commit()
        return ShareOut.model_validate(row)

    return router


sequences = resource_router(Sequence, "/sequences", "sequences")
maps = resource_router(PriorMap, "/maps", "maps")
