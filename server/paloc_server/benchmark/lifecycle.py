"""What changes a benchmark: creating a suite, re-designating a sequence's ground truth (a
new version, every submission scored again against it, the old version and its scores kept),
scoring everything again with the current evaluator, and taking a submission."""

from __future__ import annotations

from pathlib import Path
from typing import Any

from sqlalchemy.orm import Session

from paloc_server import crud
from paloc_server.benchmark.evaluate import SubmissionResult, score_submission
from paloc_server.benchmark.files import SubmissionError, collect
from paloc_server.benchmark.quota import claim_quota
from paloc_server.core.storage import Storage
from paloc_server.models import Run, Submission, SubmissionScore, Suite, User, utcnow
from paloc_server.services.scoring import trajectory_path


def ground_truth_run(db: Session, storage: Storage, user: User, run_id: int, name: str) -> Run:
    """A run ``user`` may designate: their own (any, for an admin) with a trajectory."""
    run = crud.get_owned(db, model=Run, ident=run_id, user=user)
    if run.state != "succeeded" or trajectory_path(db, storage, run.id) is None:
        raise SubmissionError(
            f"sequence {name}: run {run_id} has no ground truth yet (state {run.state})"
        )
    return run


def create_suite(
    db: Session,
    storage: Storage,
    owner: User,
    fields: dict[str, Any],
    sequences: list[tuple[str, int, bool]],
) -> Suite:
    if crud.suite_by_name(db, name=fields["name"]) is not None:
        raise crud.ConflictError(f"a benchmark named {fields['name']!r} exists already")
    names = [name for name, _, _ in sequences]
    repeated = sorted({n for n in names if names.count(n) > 1})
    if repeated:
        raise SubmissionError(f"sequences: {', '.join(repeated)} named more than once")
    for name, run_id, _ in sequences:
        ground_truth_run(db, storage, owner, run_id, name)
    suite = Suite(owner_id=owner.id, **fields)
    db.add(suite)
    db.flush()
    crud.add_version(db, suite=suite, sequences=sequences, note="created")
    return suite


def store_score(
    db: Session, submission: Submission, version: int, result: SubmissionResult
) -> SubmissionScore:
    """Insert or replace the submission's score against ``version``."""
    row = crud.score_of(db, submission_id=submission.id, version=version) or SubmissionScore(
        submission_id=submission.id, version=version
    )
    row.evaluator_version = result.evaluator_version
    row.sequences = result.sequences
    row.scored_at = utcnow()
    for name, value in result.overall.items():
        setattr(row, name, value)
    db.add(row)
    db.flush()
    return row


def _stored_files(storage: Storage, submission: Submission) -> dict[str, tuple[str, Path]]:
    return {
        name: (entry["filename"], storage.path(entry["key"]))
        for name, entry in submission.files.items()
    }


def rescore(db: Session, storage: Storage, suite: Suite, version: int | None = None) -> int:
    """Score every submission of the suite against ``version`` (the current one) with the
    current evaluator; a submission the version cannot score keeps a row saying why."""
    number = version or suite.version
    sequences = crud.sequences_of(db, suite=suite, version=number)
    submissions = crud.submissions_of(db, suite_id=suite.id)
    for submission in submissions:
        files = _stored_files(storage, submission)
        result = score_submission(db, storage, suite, sequences, files, strict=False)
        store_score(db, submission, number, result)
    return len(submissions)


def designate(
    db: Session,
    storage: Storage,
    suite: Suite,
    user: User,
    name: str,
    run_id: int,
    hidden: bool | None,
) -> int:
    """Make ``run_id`` the ground truth of sequence ``name`` in a new version (hidden as the
    sequence was, unless ``hidden`` says otherwise); returns how many submissions were
    scored again."""
    crud.check_maintainer(suite=suite, user=user)
    current = crud.sequences_of(db, suite=suite)
    if name not in {s.name for s in current}:
        raise crud.NotFoundError(f"benchmark {suite.name!r} sequence", name)
    ground_truth_run(db, storage, user, run_id, name)
    rows = [
        (s.name, run_id, s.hidden if hidden is None else hidden)
        if s.name == name
        else (s.name, s.run_id, s.hidden)
        for s in current
    ]
    crud.add_version(
        db, suite=suite, sequences=rows, note=f"sequence {name}: ground truth run {run_id}"
    )
    return rescore(db, storage, suite)


def submit(
    db: Session,
    storage: Storage,
    suite: Suite,
    user: User,
    label: str,
    files: list[tuple[str, Path]],
    workdir: Path,
    limit: int,
) -> Submission:
    """Take a quota slot (kept when the submission is refused), validate and score every
    file, then store the submission."""
    claim_quota(db, suite, user)
    sequences = crud.sequences_of(db, suite=suite)
    found = collect(files, [s.name for s in sequences], workdir, limit)
    result = score_submission(db, storage, suite, sequences, found)
    stored = {}
    for name, (filename, path) in found.items():
        key, sha = storage.put_file(path, suffix=path.suffix)
        stored[name] = {"filename": filename, "key": key, "sha256": sha}
    submission = Submission(suite_id=suite.id, owner_id=user.id, label=label, files=stored)
    db.add(submission)
    db.flush()
    store_score(db, submission, suite.version, result)
    return submission
