"""Resumable (tus) uploads."""

from __future__ import annotations

from datetime import datetime

from paloc_server.schemas.base import ORM


class UploadOut(ORM):
    id: str
    kind: str
    filename: str
    name: str
    length: int
    offset: int = 0
    state: str
    reason: str | None
    sha256: str | None
    expected_sha256: str | None
    resource_id: int | None
    duplicate: bool
    created_at: datetime
