"""Runs: create (queue), list, status with progress, cancel, logs, outputs, comparison."""

from __future__ import annotations

import hashlib
import json
import logging
import shutil
import tempfile
from pathlib import Path as FsPath
from typing import Annotated, Literal

from fastapi import APIRouter, HTTPException, Path, Query
from fastapi.concurrency import run_in_threadpool
from fastapi.responses import FileResponse, HTMLResponse, PlainTextResponse, Response
from starlette.background import BackgroundTask

from paloc.export.deliver import ExportRequest
from paloc_server import crud
from paloc_server.api.deps import DB, CurrentUser, SettingsDep, StorageDep
from paloc_server.benchmark.hidden import guard_truth, hidden_from, sees_truth
from paloc_server.models import Artifact, PriorMap, Run, Sequence, User
from paloc_server.schemas import (
    Comparison,
    RunCreate,
    RunDetail,
    RunOut,
    ShareCreate,
    ShareOut,
    SimulatorAte,
)
from paloc_server.services.compare import compare_runs
from paloc_server.services.run_report import ReportUnreadableError, visible_report
from paloc_server.services.scoring import trajectory_path
from paloc_server.services.simulator_truth import ate_against_truth, truth_path
from paloc_server.services.trajectory_export import certificate_page, export_trajectory

log = logging.getLogger("paloc_server")
router = APIRouter(prefix="/runs", tags=["runs"])
Id = Path(ge=1, le=2**31 - 1)
LOG_TAIL = 1024 * 1024


def run_detail(db: DB, run: Run, user: User | None = None) -> RunDetail:
    """The run's status; for a hidden benchmark ground truth that ``user`` may not see, the
    initial pose (a pose of the ground truth) is left out and ``ground_truth_hidden`` says
    by which benchmark."""
    detail = RunDetail.model_validate(run)
    if user is not None:
        detail.ground_truth_hidden = hidden_from(db, user, run)
        if detail.ground_truth_hidden:
            detail.initial_pose = None
    detail.attempts = crud.attempts_of(db, run_id=run.id)
    detail.artifacts = crud.artifacts_of(db, run_id=run.id)
    return detail


def _check_request(body: RunCreate) -> None:
    """What the worker would refuse, refused now (``ConfigError`` is a 422 naming the field):
    the engine config with its preset and overrides, and the initial pose."""
    from paloc.core.pose import initial_pose_matrix
    from paloc.engine.config_loader import load_config

    load_config(preset=body.preset or None, overrides=body.overrides)
    initial_pose_matrix(body.initial_pose)


@router.post("", response_model=RunDetail, status_code=201, summary="Queue a run")
async def create(body: RunCreate, db: DB, user: CurrentUser, settings: SettingsDep) -> RunDetail:
    sequence = crud.get_visible(db, model=Sequence, ident=body.sequence_id, user=user)
    prior_map = crud.get_visible(db, model=PriorMap, ident=body.map_id, user=user)
    await run_in_threadpool(_check_request, body)
    run = crud.create_run(
        db,
        owner=user,
        sequence=sequence,
        prior_map=prior_map,
        preset=body.preset,
        overrides=body.overrides,
        initial_pose=body.initial_pose,
        max_attempts=settings.max_attempts,
    )
    db.commit()
    from paloc_server.jobs.tasks import enqueue

    try:
        await run_in_threadpool(enqueue, run.id)
    except Exception:  # queue unreachable: the run is stored, the reaper enqueues it later
        log.exception("could not enqueue run %s", run.id)
    return run_detail(db, run)


@router.get("", response_model=list[RunOut], summary="List runs")
def list_runs(
    db: DB,
    user: CurrentUser,
    state: Annotated[str | None, Query(max_length=16)] = None,
    sequence_id: Annotated[int | None, Query(ge=1, le=2**31 - 1)] = None,
    verdict: Annotated[
        Literal["pass", "degraded", "fail", "none"] | None,
        Query(description="quality verdict; `none`: runs without one (not succeeded yet)"),
    ] = None,
    sort: Annotated[
        Literal["newest", "oldest", "verdict", "coverage", "gap"],
        Query(
            description="`verdict`: fail, degraded, pass, then the rest; `coverage`: lowest "
            "certified coverage first; `gap`: longest uncertified gap first"
        ),
    ] = "newest",
    limit: Annotated[int, Query(ge=1, le=1000)] = 100,
) -> list[Run | RunOut]:
    runs = crud.runs_of(
        db,
        user=user,
        order=sort,
        limit=limit,
        state=state,
        sequence_id=sequence_id,
        verdict=verdict,
    )
    hidden = crud.hidden_run_ids(db, run_ids=[r.id for r in runs if not sees_truth(user, r)])
    return [
        RunOut.model_validate(r).model_copy(update={"initial_pose": None}) if r.id in hidden else r
        for r in runs
    ]


@router.get(
    "/compare",
    response_model=Comparison,
    summary="Compare runs: states, summaries and trajectory differences to the first",
)
def compare(
    db: DB,
    user: CurrentUser,
    storage: StorageDep,
    ids: Annotated[list[int], Query(min_length=2, max_length=10)],
) -> Comparison:
    runs = [crud.get_visible(db, model=Run, ident=i, user=user) for i in ids if 0 < i < 2**31]
    if len(runs) < 2:
        raise HTTPException(422, "give at least two valid run ids")
    for run in runs:
        guard_truth(db, user, run)
    paths = [(r.id, trajectory_path(db, storage, r.id)) for r in runs]
    return Comparison(
        runs=[run_detail(db, r, user) for r in runs],
        reference_run_id=runs[0].id,
        differences=compare_runs(paths),
    )


@router.get("/{ident}", response_model=RunDetail, summary="Run status, progress, attempts")
def get_run(db: DB, user: CurrentUser, ident: int = Id) -> RunDetail:
    return run_detail(db, crud.get_visible(db, model=Run, ident=ident, user=user), user)


@router.get(
    "/{ident}/simulator-truth",
    response_model=SimulatorAte,
    summary="ATE against the simulator's exact ground truth (a simulated sequence: the demo)",
)
def simulator_truth(
    db: DB, user: CurrentUser, storage: StorageDep, ident: int = Id
) -> SimulatorAte:
    run = crud.get_visible(db, model=Run, ident=ident, user=user)
    guard_truth(db, user, run)
    reference = truth_path(storage, db.get(Sequence, run.sequence_id))
    if reference is None:
        raise HTTPException(
            404,
            f"run {ident}'s sequence has no simulator ground truth (the demo's has: it is "
            "simulated)",
        )
    estimate = trajectory_path(db, storage, ident)
    if estimate is None:
        raise HTTPException(409, f"run {ident} has no trajectory yet ({run.state})")
    return SimulatorAte(**ate_against_truth(reference, estimate))


@router.post(
    "/{ident}/cancel",
    response_model=RunOut,
    status_code=202,
    summary="Cancel: a queued run at once, a running one by killing its process group",
)
def cancel(db: DB, user: CurrentUser, ident: int = Id) -> Run:
    run = crud.get_owned(db, model=Run, ident=ident, user=user)
    if run.state in ("succeeded", "failed", "cancelled"):
        raise HTTPException(409, f"run {ident} is already {run.state}")
    crud.cancel_run(db, run_id=ident)
    db.commit()
    db.refresh(run)
    return run


@router.post(
    "/{ident}/shares",
    response_model=ShareOut,
    status_code=201,
    summary="Share read access to a run (status, outputs, evaluations)",
)
def share(body: ShareCreate, db: DB, user: CurrentUser, ident: int = Id) -> ShareOut:
    row = crud.share(db, model=Run, ident=ident, owner=user, username=body.username)
    db.commit()
    return ShareOut.model_validate(row)


@router.get(
    "/{ident}/logs",
    response_class=PlainTextResponse,
    summary="Log of an attempt (the latest by default), last 1 MiB",
)
def logs(
    db: DB,
    user: CurrentUser,
    storage: StorageDep,
    ident: int = Id,
    attempt: Annotated[int | None, Query(ge=1, le=1000)] = None,
) -> PlainTextResponse:
    run = crud.get_visible(db, model=Run, ident=ident, user=user)
    guard_truth(db, user, run)  # a log may print poses
    number = attempt or run.attempt
    row = crud.attempt_of(db, run_id=ident, number=number)
    if row is None:
        raise HTTPException(404, f"run {ident} has no attempt {number}")
    path = storage.path(row.log_key) if row.log_key else storage.work_dir(ident, number) / "log.txt"
    if not path.exists():
        return PlainTextResponse("")
    with open(path, "rb") as handle:
        handle.seek(max(0, path.stat().st_size - LOG_TAIL))
        return PlainTextResponse(handle.read().decode(errors="replace"))


@router.get(
    "/{ident}/trajectory",
    summary="The ground truth at any stamps, in any frame and format",
    response_class=FileResponse,
)
async def trajectory(
    db: DB,
    user: CurrentUser,
    storage: StorageDep,
    settings: SettingsDep,
    ident: int = Id,
    at: Annotated[
        str | None,
        Query(max_length=2_000_000, description="Comma-separated stamps (s, or ns of 16+ digits)."),
    ] = None,
    rate: Annotated[
        float | None, Query(gt=0, le=2000, description="Stamps every 1/rate s.")
    ] = None,
    topic: Annotated[
        str | None, Query(max_length=256, description="The header stamps of a topic of the bag.")
    ] = None,
    frame: Annotated[
        str, Query(max_length=128, description="imu, lidar or a /tf_static frame of the bag.")
    ] = "imu",
    extrinsic: Annotated[
        str | None,
        Query(
            max_length=1024, description="T_imu_sensor: 16 numbers (4x4) or 7 (x y z qx qy qz qw)."
        ),
    ] = None,
    format: Annotated[  # noqa: A002 - the query parameter's public name
        Literal["tum", "kitti", "euroc", "csv", "bag", "mcap"], Query()
    ] = "tum",
    imu: Annotated[bool, Query(description="false: SE(3) interpolation between frames.")] = True,
) -> FileResponse:
    """Poses between LiDAR frames from the IMU's motion, with covariance and certification; a
    stamp in an uncertified span is flagged in every format, one outside the run has no pose.
    KITTI (poses + times) and MCAP (a bag directory) come as a zip."""
    run = crud.get_visible(db, model=Run, ident=ident, user=user)
    guard_truth(db, user, run)
    scratch = FsPath(tempfile.mkdtemp(dir=storage.root / "tmp", prefix="export-"))
    try:
        stamps = None
        if at is not None:
            stamps = scratch / "stamps.txt"
            stamps.write_text(at.replace(",", "\n"))
        request = ExportRequest(stamps, rate, topic, None, frame, extrinsic, format, imu)
        path, name = await run_in_threadpool(
            export_trajectory, db, storage, settings, run, request, scratch
        )
    except BaseException:
        shutil.rmtree(scratch, ignore_errors=True)
        raise
    media = "application/zip" if name.endswith(".zip") else "application/octet-stream"
    if format in ("tum", "kitti", "euroc", "csv") and not name.endswith(".zip"):
        media = "text/csv" if name.endswith(".csv") else "text/plain"
    return FileResponse(
        path,
        media_type=media,
        filename=name,
        background=BackgroundTask(shutil.rmtree, scratch, ignore_errors=True),
    )


@router.get(
    "/{ident}/certificate",
    summary="The run's certificate: one self-contained HTML page to publish",
    response_class=HTMLResponse,
)
async def certificate(
    db: DB, user: CurrentUser, storage: StorageDep, settings: SettingsDep, ident: int = Id
) -> HTMLResponse:
    """Verdict, coverage, certification along time, top view, sigma along the path, degenerate
    segments, the inputs' sha256, engine version, config hash and thresholds; print it from
    the browser for the PDF."""
    run = crud.get_visible(db, model=Run, ident=ident, user=user)
    guard_truth(db, user, run)
    with tempfile.TemporaryDirectory(dir=storage.root / "tmp", prefix="certificate-") as tmp:
        page = await run_in_threadpool(certificate_page, db, storage, settings, run, FsPath(tmp))
    return HTMLResponse(page)


def _report(
    db: DB, storage: StorageDep, settings: SettingsDep, run: Run, artifact: Artifact
) -> Response:
    """The engine's ``run.json`` as the user may see it (``services.run_report``)."""
    try:
        document = visible_report(db, storage, settings, run, storage.path(artifact.storage_key))
    except ReportUnreadableError as error:
        raise HTTPException(409, str(error)) from None
    body = json.dumps(document, indent=2).encode()
    return Response(
        body,
        media_type=artifact.media_type,
        headers={
            "X-Sha256": hashlib.sha256(body).hexdigest(),
            "Content-Disposition": f'attachment; filename="{artifact.filename}"',
        },
    )


@router.get("/{ident}/artifacts/{kind}", summary="Download one output", response_class=FileResponse)
def download(
    db: DB,
    user: CurrentUser,
    storage: StorageDep,
    settings: SettingsDep,
    kind: Annotated[str, Path(max_length=64)],
    ident: int = Id,
) -> Response:
    run = crud.get_visible(db, model=Run, ident=ident, user=user)
    guard_truth(db, user, run)
    artifact = crud.artifact_of(db, run_id=ident, kind=kind)
    if artifact is None:
        raise HTTPException(404, f"run {ident} has no output {kind!r}")
    if kind == "report":
        return _report(db, storage, settings, run, artifact)
    return FileResponse(
        storage.path(artifact.storage_key),
        media_type=artifact.media_type,
        filename=artifact.filename,
        headers={"X-Sha256": artifact.sha256},
    )
