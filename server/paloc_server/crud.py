"""Database operations shared by the routes, the CLI (admin, demo) and the tests.

Visibility rule: admins see everything; a member sees what they own and what was shared
with them; anything else is reported as not found, so ids of others do not leak.
"""

from __future__ import annotations

from datetime import timedelta
from typing import Any, TypeVar

from sqlalchemy import Select, case, delete, or_, select, update
from sqlalchemy.orm import Session

from paloc_server.core.security import hash_password
from paloc_server.models import (
    ApiToken,
    Artifact,
    Evaluation,
    PriorMap,
    Run,
    RunAttempt,
    Sequence,
    Share,
    Upload,
    User,
    utcnow,
)

T = TypeVar("T", Sequence, PriorMap, Run)
KINDS: dict[str, type] = {"sequence": Sequence, "map": PriorMap, "run": Run}


class NotFoundError(Exception):
    def __init__(self, kind: str, ident: object):
        self.kind = kind
        super().__init__(f"{kind} {ident} not found")


class ForbiddenError(Exception):
    """The caller may see the resource but not change it."""


class ConflictError(Exception):
    """The change clashes with what exists (409), e.g. a name already taken."""


def create_user(
    db: Session, username: str, role: str = "member", password: str | None = None
) -> User:
    if role not in ("admin", "member"):
        raise ValueError(f"role must be admin or member, not {role!r}")
    user = User(
        username=username, role=role, password_hash=hash_password(password) if password else None
    )
    db.add(user)
    db.flush()
    return user


def user_by_name(db: Session, username: str) -> User | None:
    return db.scalar(select(User).where(User.username == username))


def users(db: Session) -> list[User]:
    return list(db.scalars(select(User).order_by(User.id)))


def tokens_of(db: Session, user_id: int) -> list[ApiToken]:
    """A user's API tokens, revoked and expired ones included, oldest first."""
    return list(
        db.scalars(select(ApiToken).where(ApiToken.user_id == user_id).order_by(ApiToken.id))
    )


def revoke_tokens(db: Session, user_id: int) -> int:
    """Revoke every token of a user (a lost laptop, a leaked CI secret); how many were live."""
    return db.execute(
        update(ApiToken).where(ApiToken.user_id == user_id, ~ApiToken.revoked).values(revoked=True)
    ).rowcount


def rotate_sign_in_tokens(db: Session, user: User, keep: int) -> None:
    """Sign-in does not grow the token list: expired or revoked sign-in tokens, and the
    oldest live ones beyond ``keep``, are deleted (which revokes them)."""
    mine = (ApiToken.user_id == user.id, ApiToken.sign_in)
    db.execute(
        delete(ApiToken).where(*mine, or_(ApiToken.revoked, ApiToken.expires_at <= utcnow()))
    )
    live = db.scalars(select(ApiToken.id).where(*mine).order_by(ApiToken.id.desc())).all()
    if len(live) > keep:
        db.execute(delete(ApiToken).where(ApiToken.id.in_(live[keep:])))


def unfinished_uploads(db: Session, older_than: timedelta) -> list[Upload]:
    """Uploads still in progress that were started more than ``older_than`` ago."""
    return list(
        db.scalars(
            select(Upload).where(
                Upload.state == "uploading", Upload.created_at < utcnow() - older_than
            )
        )
    )


def _kind_of(model: type) -> str:
    return next(k for k, m in KINDS.items() if m is model)


def visible(stmt: Select, model: type, user: User) -> Select:
    """Restrict a select over ``model`` to rows ``user`` may read."""
    if user.role == "admin":
        return stmt
    shared = select(Share.resource_id).where(
        Share.kind == _kind_of(model), Share.user_id == user.id
    )
    return stmt.where(or_(model.owner_id == user.id, model.id.in_(shared)))


def get_visible(db: Session, model: type[T], ident: int, user: User) -> T:
    obj = db.scalar(visible(select(model).where(model.id == ident), model, user))
    if obj is None:
        raise NotFoundError(_kind_of(model), ident)
    return obj


def get_owned(db: Session, model: type[T], ident: int, user: User) -> T:
    """Like ``get_visible`` but for changes: a shared reader gets 403."""
    obj = get_visible(db, model, ident, user)
    if user.role != "admin" and obj.owner_id != user.id:
        raise ForbiddenError(f"{_kind_of(model)} {ident} is shared with you read-only")
    return obj


def share(db: Session, model: type, ident: int, owner: User, username: str) -> Share:
    get_owned(db, model, ident, owner)
    target = user_by_name(db, username)
    if target is None:
        raise NotFoundError("user", username)
    kind = _kind_of(model)
    existing = db.scalar(
        select(Share).where(
            Share.kind == kind, Share.resource_id == ident, Share.user_id == target.id
        )
    )
    if existing:
        return existing
    row = Share(kind=kind, resource_id=ident, user_id=target.id)
    db.add(row)
    db.flush()
    return row


def find_duplicate(
    db: Session, kind: str, owner_id: int, sha256: str
) -> Sequence | PriorMap | None:
    model = Sequence if kind == "sequence" else PriorMap
    return db.scalar(select(model).where(model.owner_id == owner_id, model.sha256 == sha256))


def add_resource(
    db: Session,
    kind: str,
    owner_id: int,
    name: str,
    filename: str,
    sha256: str,
    size: int,
    storage_key: str,
    info: dict[str, Any],
) -> Sequence | PriorMap:
    model = Sequence if kind == "sequence" else PriorMap
    obj = model(
        owner_id=owner_id,
        name=name or filename,
        filename=filename,
        sha256=sha256,
        size=size,
        storage_key=storage_key,
        info=info,
    )
    db.add(obj)
    db.flush()
    return obj


def create_run(
    db: Session,
    owner: User,
    sequence: Sequence,
    prior_map: PriorMap,
    preset: str,
    overrides: dict[str, Any],
    initial_pose: list[Any] | None,
    max_attempts: int,
) -> Run:
    run = Run(
        owner_id=owner.id,
        sequence_id=sequence.id,
        map_id=prior_map.id,
        preset=preset,
        overrides=overrides,
        initial_pose=initial_pose,
        max_attempts=max_attempts,
        state="queued",
        progress={"stage": "queued"},
    )
    db.add(run)
    db.flush()
    return run


# worst first: fail, degraded, pass, then runs without a verdict
_VERDICT_RANK = case({"fail": 0, "degraded": 1, "pass": 2}, value=Run.quality_verdict, else_=3)
RUN_ORDERS = {
    "newest": (Run.id.desc(),),
    "oldest": (Run.id.asc(),),
    "verdict": (_VERDICT_RANK, Run.id.desc()),
    "coverage": (Run.certified_coverage.asc().nulls_last(), Run.id.desc()),
    "gap": (Run.longest_gap_s.desc().nulls_last(), Run.id.desc()),
}


def runs_of(
    db: Session,
    user: User,
    order: str = "newest",
    limit: int = 100,
    state: str | None = None,
    sequence_id: int | None = None,
    verdict: str | None = None,
) -> list[Run]:
    """The runs ``user`` may see, filtered (``verdict="none"``: runs without one)."""
    stmt = visible(select(Run), Run, user)
    if state:
        stmt = stmt.where(Run.state == state)
    if sequence_id:
        stmt = stmt.where(Run.sequence_id == sequence_id)
    if verdict:
        stmt = stmt.where(
            Run.quality_verdict.is_(None) if verdict == "none" else Run.quality_verdict == verdict
        )
    return list(db.scalars(stmt.order_by(*RUN_ORDERS[order]).limit(limit)))


def attempts_of(db: Session, run_id: int) -> list[RunAttempt]:
    stmt = select(RunAttempt).where(RunAttempt.run_id == run_id)
    return list(db.scalars(stmt.order_by(RunAttempt.attempt)))


def attempt_of(db: Session, run_id: int, number: int) -> RunAttempt | None:
    return db.scalar(
        select(RunAttempt).where(RunAttempt.run_id == run_id, RunAttempt.attempt == number)
    )


def artifacts_of(db: Session, run_id: int) -> list[Artifact]:
    stmt = select(Artifact).where(Artifact.run_id == run_id)
    return list(db.scalars(stmt.order_by(Artifact.kind)))


def artifact_of(db: Session, run_id: int, kind: str) -> Artifact | None:
    return db.scalar(select(Artifact).where(Artifact.run_id == run_id, Artifact.kind == kind))


def cancel_run(db: Session, run_id: int) -> None:
    """A queued run is cancelled at once; a running one is asked to stop (its worker kills
    the compute process). Both in one transaction, whatever the run's state turns out to be."""
    db.execute(
        update(Run)
        .where(Run.id == run_id, Run.state == "queued")
        .values(
            state="cancelled",
            cancel_requested=True,
            finished_at=utcnow(),
            progress={"stage": "cancelled"},
        )
    )
    db.execute(
        update(Run).where(Run.id == run_id, Run.state == "running").values(cancel_requested=True)
    )


def run_fingerprints(db: Session, user: User, run_id: int | None, limit: int) -> list[Any]:
    """(id, state, progress, attempt) of the newest runs ``user`` may see (or of one)."""
    stmt = visible(select(Run.id, Run.state, Run.progress, Run.attempt), Run, user)
    if run_id is not None:
        stmt = stmt.where(Run.id == run_id)
    return list(db.execute(stmt.order_by(Run.id.desc()).limit(limit)).all())


def runs_by_ids(db: Session, ids: list[int]) -> list[Run]:
    if not ids:
        return []
    return list(db.scalars(select(Run).where(Run.id.in_(ids)).order_by(Run.id)))


def resources_of(db: Session, model: type[T], user: User, limit: int = 500) -> list[T]:
    """The newest sequences or maps ``user`` may see."""
    stmt = visible(select(model), model, user).order_by(model.id.desc())
    return list(db.scalars(stmt.limit(limit)))


def used_by_runs(db: Session, model: type, ident: int) -> bool:
    """Whether a run uses the sequence or map ``ident``."""
    column = Run.sequence_id if model is Sequence else Run.map_id
    return db.scalar(select(Run.id).where(column == ident).limit(1)) is not None


def uploads_of(db: Session, user: User, limit: int = 200) -> list[Upload]:
    stmt = select(Upload).where(Upload.owner_id == user.id)
    return list(db.scalars(stmt.order_by(Upload.created_at.desc()).limit(limit)))


def get_visible_evaluation(db: Session, ident: int, user: User) -> Evaluation:
    """An evaluation as its owner, an admin or a reader of its run may see it (else not
    found); a hidden ground truth's guard is the caller's (``benchmark.hidden``)."""
    evaluation = db.get(Evaluation, ident)
    if evaluation is None:
        raise NotFoundError("evaluation", ident)
    if user.role != "admin" and evaluation.owner_id != user.id:
        get_visible(db, Run, evaluation.run_id, user)  # readers of the run may see it
    return evaluation


def evaluations_of_run(db: Session, run_id: int) -> list[Evaluation]:
    stmt = select(Evaluation).where(Evaluation.run_id == run_id)
    return list(db.scalars(stmt.order_by(Evaluation.id)))


def scored_on_sequence(db: Session, sequence_id: int) -> list[Any]:
    """(evaluation, its run's verdict) of every scored evaluation on the sequence's runs, best
    ATE first."""
    return list(
        db.execute(
            select(Evaluation, Run.quality_verdict)
            .join(Run, Run.id == Evaluation.run_id)
            .where(Run.sequence_id == sequence_id, Evaluation.ate_rmse.is_not(None))
            .order_by(Evaluation.ate_rmse, Evaluation.id)
        ).all()
    )
