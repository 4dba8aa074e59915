"""Database operations shared by the routes, the CLI (admin, demo) and the tests.

Visibility rule: admins see everything; a member sees what they own and what was shared
with them; anything else is reported as not found, so ids of others do not leak.
"""

from __future__ import annotations

from datetime import timedelta
from typing import Any, TypeVar

from sqlalchemy import Select, delete, or_, select, update
from sqlalchemy.orm import Session

from paloc_server.core.security import hash_password
from paloc_server.models import ApiToken, PriorMap, Run, Sequence, Share, Upload, User, utcnow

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
