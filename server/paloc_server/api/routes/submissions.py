"""Benchmark submissions: one trajectory per sequence, as form files (separate files or a
zip) or as finished tus uploads of kind ``trajectory``; validated and scored at once."""

from __future__ import annotations

import tempfile
from pathlib import Path as FsPath
from typing import Annotated

from fastapi import APIRouter, File, Form, HTTPException, Path, UploadFile
from fastapi.concurrency import run_in_threadpool
from sqlalchemy.orm import Session

from paloc_server import crud
from paloc_server.api.deps import (
    DB,
    CurrentUser,
    SettingsDep,
    StorageDep,
    SuiteVersionQuery,
    only_form_fields,
)
from paloc_server.benchmark import lifecycle
from paloc_server.benchmark.presentation import submission_detail, submission_out
from paloc_server.core.config import Settings
from paloc_server.core.storage import Storage
from paloc_server.filenames import clean_filename, clean_label
from paloc_server.models import Upload, User
from paloc_server.schemas import SubmissionDetail, SubmissionFromUploads, SubmissionOut
from paloc_server.spooling import spool_upload

router = APIRouter(tags=["benchmarks"])
Id = Path(ge=1, le=2**31 - 1)


def _submit(
    db: Session,
    storage: Storage,
    settings: Settings,
    user: User,
    suite_id: int,
    label: str,
    files: list[tuple[str, FsPath]],
    workdir: FsPath,
) -> SubmissionDetail:
    suite = crud.get_suite(db, ident=suite_id)
    limit = settings.max_small_upload_bytes
    submission = lifecycle.submit(db, storage, suite, user, label, files, workdir, limit)
    db.commit()
    return submission_detail(db, user, suite, submission, suite.version)


@router.post(
    "/suites/{ident}/submissions",
    response_model=SubmissionDetail,
    status_code=201,
    summary="Submit one trajectory per sequence (files named by sequence, or one zip)",
)
async def create(
    db: DB,
    user: CurrentUser,
    storage: StorageDep,
    settings: SettingsDep,
    files: Annotated[list[UploadFile], File(description="NAME.tum per sequence, or a zip")],
    label: Annotated[str, Form(max_length=255)] = "",
    ident: int = Id,
    _form: None = only_form_fields("files", "label"),
) -> SubmissionDetail:
    crud.get_suite(db, ident=ident)
    with tempfile.TemporaryDirectory(dir=storage.root / "tmp") as tmp:
        workdir, spooled = FsPath(tmp), []
        for index, upload in enumerate(files):
            name = clean_filename(upload.filename or "")
            target = workdir / str(index)
            target.mkdir()
            suffix = FsPath(name).suffix.lower()
            path = await run_in_threadpool(
                spool_upload, upload, settings.max_small_upload_bytes, target, suffix
            )
            spooled.append((name, path))
        return await run_in_threadpool(
            _submit, db, storage, settings, user, ident, clean_label(label), spooled, workdir
        )


@router.post(
    "/suites/{ident}/submissions/uploads",
    response_model=SubmissionDetail,
    status_code=201,
    summary="Submit finished tus uploads (kind trajectory): one per sequence, or one zip",
)
async def create_from_uploads(
    body: SubmissionFromUploads,
    db: DB,
    user: CurrentUser,
    storage: StorageDep,
    settings: SettingsDep,
    ident: int = Id,
) -> SubmissionDetail:
    files = []
    for upload_id in body.uploads:
        upload = db.get(Upload, upload_id)
        if upload is None or upload.owner_id != user.id:
            raise HTTPException(404, f"upload {upload_id} not found")
        if upload.kind != "trajectory" or upload.state != "complete" or not upload.storage_key:
            raise HTTPException(
                409, f"upload {upload_id} ({upload.filename}) is not a finished trajectory upload"
            )
        files.append((upload.filename, storage.path(upload.storage_key)))
    with tempfile.TemporaryDirectory(dir=storage.root / "tmp") as tmp:
        return await run_in_threadpool(
            _submit, db, storage, settings, user, ident, clean_label(body.label), files, FsPath(tmp)
        )


@router.get(
    "/suites/{ident}/submissions",
    response_model=list[SubmissionOut],
    summary="A benchmark's submissions, newest first, scored against a version",
)
def list_submissions(
    db: DB,
    user: CurrentUser,
    ident: int = Id,
    mine: bool = False,
    version: SuiteVersionQuery = None,
) -> list[SubmissionOut]:
    suite = crud.get_suite(db, ident=ident)
    number = version or suite.version
    scores = {
        s.id: (score, name) for s, score, name in crud.scores_of(db, suite_id=ident, version=number)
    }
    rows = crud.submissions_of(db, suite_id=ident, owner_id=user.id if mine else None)
    return [
        submission_out(s, *scores.get(s.id, (None, "")), number)
        for s in rows
        if s.id in scores or mine
    ]


@router.get(
    "/submissions/{ident}",
    response_model=SubmissionDetail,
    summary="A submission's scores per sequence (hidden sequences: aggregate figures only)",
)
def get_one(
    db: DB,
    user: CurrentUser,
    ident: int = Id,
    version: SuiteVersionQuery = None,
) -> SubmissionDetail:
    submission = crud.get_submission(db, ident=ident)
    suite = crud.get_suite(db, ident=submission.suite_id)
    return submission_detail(db, user, suite, submission, version or suite.version)
