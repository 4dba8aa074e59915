"""Evaluations: score a SLAM trajectory (and optionally its map) against a run's ground
truth; list them per run and rank them per sequence (leaderboard)."""

from __future__ import annotations

import tempfile
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path as FsPath
from typing import Annotated

from fastapi import APIRouter, File, Form, HTTPException, Path, UploadFile
from fastapi.concurrency import run_in_threadpool
from pydantic import ValidationError

from paloc.errors import PalocError
from paloc_server import crud
from paloc_server.api.deps import DB, CurrentUser, SettingsDep, StorageDep, only_form_fields
from paloc_server.benchmark.hidden import guard_truth, visible_evaluation
from paloc_server.core.storage import Storage
from paloc_server.models import Evaluation, PriorMap, Run, Sequence
from paloc_server.redact import user_message
from paloc_server.schemas import EvaluationOut, LeaderboardEntry
from paloc_server.services.scoring import (
    ScoreParams,
    headline,
    score_against_run,
    score_map,
    trajectory_path,
)
from paloc_server.spooling import spool_upload

router = APIRouter(tags=["evaluations"])
Id = Path(ge=1, le=2**31 - 1)
TRAJECTORY_SUFFIXES = {"tum": ".tum", "kitti": ".kitti", "euroc": ".csv"}


def _suffix(filename: str | None, fmt: str, allowed: tuple[str, ...] | None = None) -> str:
    suffix = FsPath(filename or "").suffix.lower()
    if allowed is not None:
        if suffix not in allowed:
            raise HTTPException(415, f"map must be one of {', '.join(allowed)}")
        return suffix
    return TRAJECTORY_SUFFIXES.get(
        fmt, suffix if suffix in (".tum", ".txt", ".csv", ".kitti") else ".txt"
    )


def _score_params(params: str) -> ScoreParams:
    """The ``params`` form field, or a 422 naming the bad key."""
    try:
        return ScoreParams.model_validate_json(params)
    except ValidationError as error:
        first = error.errors()[0]
        where = ".".join(["params", *(str(p) for p in first["loc"][:1])])
        raise HTTPException(422, f"{where}: {first['msg']}") from error


@contextmanager
def _user_paths(names: dict[FsPath, str], storage: Storage) -> Iterator[None]:
    """A scoring error about an input file, as a 422 naming the user's file, not our copy."""
    try:
        yield
    except PalocError as error:
        raise HTTPException(
            422, user_message(str(error), names, [storage.root.resolve(), storage.root])
        ) from error


@router.post(
    "/runs/{ident}/evaluations",
    response_model=EvaluationOut,
    status_code=201,
    summary="Score a trajectory (TUM/KITTI/EuRoC) and optionally a map against a run",
)
async def create(
    db: DB,
    user: CurrentUser,
    storage: StorageDep,
    settings: SettingsDep,
    trajectory: Annotated[UploadFile, File(description="estimated trajectory")],
    ident: int = Id,
    label: Annotated[str, Form(max_length=255)] = "",
    params: Annotated[str, Form(max_length=4096, description="ScoreParams as JSON")] = "{}",
    map: Annotated[UploadFile | None, File(description="estimated map")] = None,
    _form: None = only_form_fields("trajectory", "label", "params", "map"),
) -> Evaluation:
    run = crud.get_visible(db, model=Run, ident=ident, user=user)
    guard_truth(db, user, run)  # scored through its benchmark, within the quota
    score = _score_params(params)
    reference = trajectory_path(db, storage, run.id)
    if run.state != "succeeded" or reference is None:
        raise HTTPException(409, f"run {ident} has no ground truth yet (state {run.state})")
    from paloc_server.services.inspect_upload import MAP_SUFFIXES

    with tempfile.TemporaryDirectory(dir=storage.root / "tmp") as tmp:
        tmpdir = FsPath(tmp)
        est = await run_in_threadpool(
            spool_upload,
            trajectory,
            settings.max_small_upload_bytes,
            tmpdir,
            _suffix(trajectory.filename, score.format),
        )
        inputs = {
            "run_id": run.id,
            "reference": "run trajectory_tum",
            "estimate": trajectory.filename,
            "label": label,
        }
        names = {
            est: trajectory.filename or "the trajectory",
            reference: f"run {run.id} trajectory",
        }
        with _user_paths(names, storage):
            report = await run_in_threadpool(
                score_against_run, db, storage, run, reference, est, score, inputs
            )
        traj_key, traj_sha = storage.put_file(est, suffix=est.suffix)
        map_key = None
        if map is not None and map.filename:
            map_suffix = _suffix(map.filename, "", MAP_SUFFIXES)
            est_map = await run_in_threadpool(
                spool_upload, map, settings.max_upload_bytes, tmpdir, map_suffix
            )
            prior = db.get(PriorMap, run.map_id)
            prior_path = storage.path(prior.storage_key)
            with _user_paths({est_map: map.filename, prior_path: prior.filename}, storage):
                report["map_evaluation"] = await run_in_threadpool(
                    score_map,
                    prior_path,
                    est_map,
                    score,
                    {"reference": "run prior map", "estimate": map.filename},
                )
            map_key = storage.put_file(est_map, suffix=map_suffix)[0]
    ate, _ = headline(report)
    evaluation = Evaluation(
        owner_id=user.id,
        run_id=run.id,
        label=label,
        trajectory_key=traj_key,
        trajectory_sha256=traj_sha,
        map_key=map_key,
        params=score.model_dump(mode="json"),
        report=report,
        ate_rmse=ate,
    )
    db.add(evaluation)
    db.commit()
    return evaluation


@router.post(
    "/evaluations/{ident}/rescore",
    response_model=EvaluationOut,
    summary="Score the stored inputs again with the current evaluator version",
)
async def rescore(db: DB, user: CurrentUser, storage: StorageDep, ident: int = Id) -> Evaluation:
    evaluation = visible_evaluation(db, user, ident)
    if user.role != "admin" and evaluation.owner_id != user.id:
        raise crud.ForbiddenError(f"evaluation {ident} belongs to another user")
    run = db.get(Run, evaluation.run_id)
    guard_truth(db, user, run)  # an evaluation from before the run was hidden is not re-run
    reference = trajectory_path(db, storage, run.id)
    if reference is None:
        raise HTTPException(409, f"run {run.id} has no ground truth any more")
    score = ScoreParams.model_validate(evaluation.params)
    inputs = evaluation.report.get("inputs", {})
    estimate = storage.path(evaluation.trajectory_key)
    with _user_paths(
        {estimate: f"evaluation {ident} trajectory", reference: f"run {run.id} trajectory"}, storage
    ):
        report = await run_in_threadpool(
            score_against_run, db, storage, run, reference, estimate, score, inputs
        )
    if evaluation.map_key:
        prior = db.get(PriorMap, run.map_id)
        with _user_paths({storage.path(evaluation.map_key): f"evaluation {ident} map"}, storage):
            report["map_evaluation"] = await run_in_threadpool(
                score_map,
                storage.path(prior.storage_key),
                storage.path(evaluation.map_key),
                score,
                evaluation.report.get("map_evaluation", {}).get("inputs", {}),
            )
    evaluation.report, evaluation.ate_rmse = report, headline(report)[0]
    db.commit()
    return evaluation


@router.get("/evaluations/{ident}", response_model=EvaluationOut, summary="One evaluation")
def get_one(db: DB, user: CurrentUser, ident: int = Id) -> Evaluation:
    return visible_evaluation(db, user, ident)


@router.get(
    "/runs/{ident}/evaluations",
    response_model=list[EvaluationOut],
    summary="Evaluations scored against a run",
)
def for_run(db: DB, user: CurrentUser, ident: int = Id) -> list[Evaluation]:
    guard_truth(db, user, crud.get_visible(db, model=Run, ident=ident, user=user))
    return crud.evaluations_of_run(db, run_id=ident)


@router.get(
    "/sequences/{ident}/leaderboard",
    response_model=list[LeaderboardEntry],
    summary="Evaluations on a sequence's runs, best ATE first, one row per label",
)
def leaderboard(db: DB, user: CurrentUser, ident: int = Id) -> list[LeaderboardEntry]:
    crud.get_visible(db, model=Sequence, ident=ident, user=user)
    rows = crud.scored_on_sequence(db, sequence_id=ident)
    best: dict[str, tuple[Evaluation, str | None]] = {}
    for row, verdict in rows:
        best.setdefault(row.label or f"evaluation {row.id}", (row, verdict))
    return [
        LeaderboardEntry(
            rank=i + 1,
            evaluation_id=e.id,
            run_id=e.run_id,
            label=label,
            ate_rmse=e.ate_rmse,
            rpe_translation_rmse=headline(e.report)[1],
            created_at=e.created_at,
            ground_truth_verdict=verdict,
            ground_truth_frames=(e.report.get("ground_truth") or {}).get("frames"),
        )
        for i, (label, (e, verdict)) in enumerate(best.items())
    ]
