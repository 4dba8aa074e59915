"""Sequences and prior maps, and sharing them (or a run)."""

from __future__ import annotations

from datetime import datetime
from typing import Any

from pydantic import Field

from paloc_server.schemas.base import ORM, Request


class ResourceOut(ORM):
    id: int
    owner_id: int
    name: str
    filename: str
    sha256: str
    size: int
    info: dict[str, Any]
    created_at: datetime


class ShareCreate(Request):
    username: str = Field(max_length=64)


class ShareOut(ORM):
    id: int
    kind: str
    resource_id: int
    user_id: int
