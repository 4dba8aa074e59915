"""Resumable (tus) uploads in progress or done."""

from __future__ import annotations

from datetime import timedelta

from sqlalchemy import select
from sqlalchemy.orm import Session

from paloc_server.models import Upload, User, utcnow


def unfinished_uploads(db: Session, *, older_than: timedelta) -> list[Upload]:
    """Uploads still in progress that were started more than ``older_than`` ago."""
    return list(
        db.scalars(
            select(Upload).where(
                Upload.state == "uploading", Upload.created_at < utcnow() - older_than
            )
        )
    )


def uploads_of(db: Session, *, user: User, limit: int = 200) -> list[Upload]:
    stmt = select(Upload).where(Upload.owner_id == user.id)
    return list(db.scalars(stmt.order_by(Upload.created_at.desc()).limit(limit)))
