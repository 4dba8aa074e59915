"""Who may read and change a sequence, a map or a run.

Admins see everything; a member sees what they own and what was shared with them; anything
else is reported as not found, so ids of others do not leak.
"""

from __future__ import annotations

from typing import TypeVar

from sqlalchemy import Select, or_, select
from sqlalchemy.orm import Session

from paloc_server.crud.errors import ForbiddenError, NotFoundError
from paloc_server.crud.users import user_by_name
from paloc_server.models import PriorMap, Run, Sequence, Share, User

T = TypeVar("T", Sequence, PriorMap, Run)
KINDS: dict[str, type] = {"sequence": Sequence, "map": PriorMap, "run": Run}


def _kind_of(model: type) -> str:
    return next(k for k, m in KINDS.items() if m is model)


def visible(stmt: Select, *, model: type, user: User) -> Select:
    """Restrict a select over ``model`` to rows ``user`` may read."""
    if user.role == "admin":
        return stmt
    shared = select(Share.resource_id).where(
        Share.kind == _kind_of(model), Share.user_id == user.id
    )
    return stmt.where(or_(model.owner_id == user.id, model.id.in_(shared)))


def get_visible(db: Session, *, model: type[T], ident: int, user: User) -> T:
    obj = db.scalar(visible(select(model).where(model.id == ident), model=model, user=user))
    if obj is None:
        raise NotFoundError(_kind_of(model), ident)
    return obj


def get_owned(db: Session, *, model: type[T], ident: int, user: User) -> T:
    """Like ``get_visible`` but for changes: a shared reader gets 403."""
    obj = get_visible(db, model=model, ident=ident, user=user)
    if user.role != "admin" and obj.owner_id != user.id:
        raise ForbiddenError(f"{_kind_of(model)} {ident} is shared with you read-only")
    return obj


def share(db: Session, *, model: type, ident: int, owner: User, username: str) -> Share:
    get_owned(db, model=model, ident=ident, user=owner)
    target = user_by_name(db, username=username)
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
