"""Sequences and prior maps: the files runs are computed from, registered once per owner
and content (sha256)."""

from __future__ import annotations

from typing import Any

from sqlalchemy import select
from sqlalchemy.orm import Session

from paloc_server.crud.access import T, visible
from paloc_server.models import PriorMap, Run, Sequence, User


def find_duplicate(
    db: Session, *, kind: str, owner_id: int, sha256: str
) -> Sequence | PriorMap | None:
    model = Sequence if kind == "sequence" else PriorMap
    return db.scalar(select(model).where(model.owner_id == owner_id, model.sha256 == sha256))


def add_resource(
    db: Session,
    *,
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


def resources_of(db: Session, *, model: type[T], user: User, limit: int = 500) -> list[T]:
    """The newest sequences or maps ``user`` may see."""
    stmt = visible(select(model), model=model, user=user).order_by(model.id.desc())
    return list(db.scalars(stmt.limit(limit)))


def used_by_runs(db: Session, *, model: type, ident: int) -> bool:
    """Whether a run uses the sequence or map ``ident``."""
    column = Run.sequence_id if model is Sequence else Run.map_id
    return db.scalar(select(Run.id).where(column == ident).limit(1)) is not None
