"""Benchmarks: create a suite, read it at any version, re-designate a sequence's ground
truth (a new version, every submission scored again), leaderboards and comparisons."""

from __future__ import annotations

from typing import Annotated

from fastapi import APIRouter, Path, Query
from fastapi.concurrency import run_in_threadpool
from fastapi.responses import PlainTextResponse

from paloc_server import crud
from paloc_server.api.deps import DB, CurrentUser, StorageDep
from paloc_server.api.deps import SuiteVersionQuery as Version
from paloc_server.benchmark import lifecycle
from paloc_server.benchmark.formula import ScoreFormula
from paloc_server.benchmark.leaderboard import Aggregate, Scored, SortKey, board, figures_of, to_csv
from paloc_server.benchmark.presentation import compare_sequences, submission_detail, suite_detail
from paloc_server.models import Suite
from paloc_server.schemas import (
    Designation,
    LeaderboardRow,
    SubmissionComparison,
    SuiteCreate,
    SuiteDetail,
    SuiteOut,
    parse_options,
)
from paloc_server.services.scoring import ScoreParams

router = APIRouter(prefix="/suites", tags=["benchmarks"])
Id = Path(ge=1, le=2**31 - 1)


@router.get("", response_model=list[SuiteOut], summary="Benchmarks, newest first")
def list_suites(db: DB, user: CurrentUser) -> list[Suite]:
    return crud.all_suites(db)


@router.post("", response_model=SuiteDetail, status_code=201, summary="Create a benchmark")
def create(body: SuiteCreate, db: DB, user: CurrentUser, storage: StorageDep) -> SuiteDetail:
    fields = {
        "name": body.name,
        "description": body.description,
        "formula": parse_options(ScoreFormula, body.formula, "formula").model_dump(),
        "params": parse_options(ScoreParams, body.params, "params").model_dump(mode="json"),
        "quota_per_day": body.quota_per_day,
    }
    sequences = [(s.name, s.run_id, s.hidden) for s in body.sequences]
    suite = lifecycle.create_suite(db, storage, user, fields, sequences)
    db.commit()
    return suite_detail(db, user, suite, None)


@router.get("/{ident}", response_model=SuiteDetail, summary="A benchmark at one version")
def get_one(db: DB, user: CurrentUser, version: Version = None, ident: int = Id) -> SuiteDetail:
    return suite_detail(db, user, crud.get_suite(db, ident=ident), version)


@router.put(
    "/{ident}/sequences/{name}",
    response_model=SuiteDetail,
    summary="Designate a sequence's ground-truth run: a new version, every submission rescored",
)
async def designate(
    body: Designation,
    db: DB,
    user: CurrentUser,
    storage: StorageDep,
    name: Annotated[str, Path(max_length=64)],
    ident: int = Id,
) -> SuiteDetail:
    suite = crud.get_suite(db, ident=ident)
    await run_in_threadpool(
        lifecycle.designate, db, storage, suite, user, name, body.run_id, body.hidden
    )
    db.commit()
    return suite_detail(db, user, suite, None)


@router.post(
    "/{ident}/rescore",
    response_model=SuiteDetail,
    summary="Score every submission again with the current evaluator (current version)",
)
async def rescore(db: DB, user: CurrentUser, storage: StorageDep, ident: int = Id) -> SuiteDetail:
    suite = crud.get_suite(db, ident=ident)
    crud.check_maintainer(suite=suite, user=user)
    await run_in_threadpool(lifecycle.rescore, db, storage, suite)
    db.commit()
    return suite_detail(db, user, suite, None)


@router.get(
    "/{ident}/leaderboard",
    response_model=list[LeaderboardRow],
    summary="One row per method label: best, latest or median of the latest N; JSON or CSV",
    responses={200: {"content": {"text/csv": {}}}},
)
def leaderboard(
    db: DB,
    user: CurrentUser,
    ident: int = Id,
    version: Version = None,
    sequence: Annotated[str | None, Query(max_length=64, description="one sequence")] = None,
    aggregate: Aggregate = "best",
    n: Annotated[int, Query(ge=1, le=100, description="median of the latest n")] = 3,
    sort: SortKey = "score",
    reverse: bool = False,
    label: Annotated[str | None, Query(max_length=255, description="labels containing")] = None,
    format: Annotated[str, Query(pattern="^(json|csv)$")] = "json",
) -> list[dict] | PlainTextResponse:
    suite = crud.get_suite(db, ident=ident)
    number = version or suite.version
    names = {s.name for s in crud.sequences_of(db, suite=suite, version=number)}
    if sequence is not None and sequence not in names:
        raise crud.NotFoundError(f"benchmark {suite.name!r} sequence", sequence)
    scored = [
        Scored(submission, username, figures)
        for submission, score, username in crud.scores_of(db, suite_id=suite.id, version=number)
        if (figures := figures_of(score, sequence)) is not None
    ]
    rows = board(scored, aggregate, n, sort, reverse, label)
    if format == "csv":
        filename = f"{suite.name}-v{number}{f'-{sequence}' if sequence else ''}.csv"
        return PlainTextResponse(
            to_csv(rows),
            media_type="text/csv",
            headers={"Content-Disposition": f'attachment; filename="{filename}"'},
        )
    return rows


@router.get(
    "/{ident}/compare",
    response_model=SubmissionComparison,
    summary="Two submissions sequence by sequence",
)
def compare(
    db: DB,
    user: CurrentUser,
    a: Annotated[int, Query(ge=1, le=2**31 - 1)],
    b: Annotated[int, Query(ge=1, le=2**31 - 1)],
    version: Version = None,
    ident: int = Id,
) -> SubmissionComparison:
    suite = crud.get_suite(db, ident=ident)
    number = version or suite.version
    first, second = (
        submission_detail(
            db, user, suite, crud.submission_of_suite(db, suite=suite, ident=i), number
        )
        for i in (a, b)
    )
    return SubmissionComparison(
        version=number, a=first, b=second, sequences=compare_sequences(first, second)
    )
