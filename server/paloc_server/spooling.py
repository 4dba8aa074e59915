"""Form-file uploads (evaluations, benchmark submissions) copied to disk in bounded chunks,
with the size limit enforced as the bytes arrive."""

from __future__ import annotations

from pathlib import Path as FsPath

from fastapi import HTTPException, UploadFile


def spool_upload(upload: UploadFile, limit: int, directory: FsPath, suffix: str) -> FsPath:
    """Copy an uploaded form file to disk in bounded chunks, enforcing the size limit."""
    target = directory / f"upload{suffix}"
    size = 0
    with open(target, "wb") as out:
        while block := upload.file.read(1024 * 1024):
            size += len(block)
            if size > limit:
                raise HTTPException(413, f"{upload.filename}: larger than {limit} bytes")
            out.write(block)
    if size == 0:
        raise HTTPException(422, f"{upload.filename}: the file is empty")
    return target
