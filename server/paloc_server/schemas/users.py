"""Users, sign-in and API tokens."""

from __future__ import annotations

from datetime import datetime
from typing import Literal

from pydantic import BaseModel, Field

from paloc_server.schemas.base import ORM, Request


class UserOut(ORM):
    id: int
    username: str
    role: str
    created_at: datetime


class UserCreate(Request):
    username: str = Field(min_length=1, max_length=64, pattern=r"^[A-Za-z0-9_.@-]+$")
    role: Literal["admin", "member"] = "member"
    password: str | None = Field(default=None, min_length=8, max_length=256)


def check_new_user(
    username: str, role: str, password: str | None, fields: dict[str, str] | None = None
) -> None:
    """The rules of ``POST /users`` (``UserCreate``) for a user made elsewhere (``paloc admin
    create-user``): a ``ConfigError`` naming the field (as ``fields`` calls it) otherwise."""
    from pydantic import ValidationError

    from paloc.errors import ConfigError

    try:
        UserCreate(username=username, role=role, password=password)  # type: ignore[arg-type]
    except ValidationError as error:
        first = error.errors()[0]
        name = str(first["loc"][0]) if first["loc"] else "username"
        raise ConfigError((fields or {}).get(name, name), first["msg"]) from None


class Login(Request):
    username: str = Field(max_length=64)
    password: str = Field(max_length=256)


class TokenCreate(Request):
    name: str = Field(default="", max_length=128)
    expires_days: float | None = Field(
        default=None,
        gt=0,
        le=3650,
        description="lifetime in days; at most (and by default) `PALOC_API_TOKEN_DAYS`",
    )


class TokenOut(ORM):
    id: int
    name: str
    created_at: datetime
    last_used_at: datetime | None
    expires_at: datetime | None
    revoked: bool
    sign_in: bool


class NewToken(BaseModel):
    token: str = Field(description="shown once; only its hash is stored")
    id: int
    expires_at: datetime | None
    user: UserOut
