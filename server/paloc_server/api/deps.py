"""What routes depend on: a database session, the current user (from an API token; every
route except ``/healthz``, ``/readyz`` and sign-in depends on ``current_user``), the app's
storage and settings.
"""

from __future__ import annotations

from collections.abc import Iterator
from datetime import timedelta
from typing import Annotated

from fastapi import Depends, HTTPException, Query, Request
from fastapi.security import APIKeyQuery, HTTPAuthorizationCredentials, HTTPBearer
from sqlalchemy.orm import Session

from paloc_server import crud
from paloc_server.core.config import Settings
from paloc_server.core.storage import Storage
from paloc_server.models import User, utcnow

LAST_USED_RESOLUTION = timedelta(minutes=1)
_bearer = HTTPBearer(auto_error=False, description="API token from `paloc admin` or sign-in")
_query_token = APIKeyQuery(
    name="token",
    auto_error=False,
    description="API token, for EventSource (it cannot send headers)",
)


def get_db(request: Request) -> Iterator[Session]:
    with request.app.state.sessionmaker() as session:
        yield session


DB = Annotated[Session, Depends(get_db)]


def current_user(
    db: DB, credentials: Annotated[HTTPAuthorizationCredentials | None, Depends(_bearer)]
) -> User:
    return user_for_token(db, credentials.credentials if credentials else None)


def user_for_token(db: Session, plain: str | None) -> User:
    """The token's user, or 401; shared by the header and the event stream's query token."""
    if not plain:
        raise HTTPException(401, "missing API token", headers={"WWW-Authenticate": "Bearer"})
    row = crud.find_token(db, plain=plain)
    if row is None:
        raise HTTPException(401, "invalid API token", headers={"WWW-Authenticate": "Bearer"})
    token, user = row
    now = utcnow()
    if token.expires_at is not None and token.expires_at <= now:
        raise HTTPException(
            401,
            "API token expired; sign in again or create a new token",
            headers={"WWW-Authenticate": "Bearer"},
        )
    if token.last_used_at is None or now - token.last_used_at > LAST_USED_RESOLUTION:
        token.last_used_at = now  # coarse, so status polling does not write on every request
        db.commit()
    return user


CurrentUser = Annotated[User, Depends(current_user)]


def stream_user(
    db: DB,
    credentials: Annotated[HTTPAuthorizationCredentials | None, Depends(_bearer)],
    token: Annotated[str | None, Depends(_query_token)],
) -> User:
    """``current_user`` that also takes ``?token=``: only for the event stream, because
    browsers' EventSource cannot set an Authorization header."""
    return user_for_token(db, token or (credentials.credentials if credentials else None))


StreamUser = Annotated[User, Depends(stream_user)]


def require_admin(user: CurrentUser) -> User:
    if user.role != "admin":
        raise HTTPException(403, "admin role required")
    return user


AdminUser = Annotated[User, Depends(require_admin)]


def get_storage(request: Request) -> Storage:
    return request.app.state.storage


def get_settings_dep(request: Request) -> Settings:
    return request.app.state.settings


StorageDep = Annotated[Storage, Depends(get_storage)]
# ``?version=`` of a benchmark: which version to read or score against
SuiteVersionQuery = Annotated[
    int | None, Query(ge=1, le=2**31 - 1, description="benchmark version; default: the current")
]
SettingsDep = Annotated[Settings, Depends(get_settings_dep)]


def only_form_fields(*names: str):  # type: ignore[no-untyped-def]
    """A dependency refusing (422) a form field the route does not take: a misspelt one
    (``parms``) is an error, not silently ignored, as in JSON bodies (``schemas.Request``)."""

    async def check(request: Request) -> None:
        kind = request.headers.get("content-type", "")
        if "multipart/form-data" not in kind and "x-www-form-urlencoded" not in kind:
            return
        unknown = sorted(set((await request.form()).keys()) - set(names))
        if unknown:
            raise HTTPException(
                422, f"{unknown[0]}: not a field of this form (it takes {', '.join(names)})"
            )

    return Depends(check)
