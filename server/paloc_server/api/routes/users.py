"""Sign-in, the current user, users (admin) and API tokens."""

from __future__ import annotations

from datetime import timedelta
from typing import Annotated

from fastapi import APIRouter, HTTPException, Path, Request
from fastapi.concurrency import run_in_threadpool

from paloc_server import crud
from paloc_server.api.deps import DB, AdminUser, CurrentUser, SettingsDep
from paloc_server.models import ApiToken, User
from paloc_server.schemas import Login, NewToken, TokenCreate, TokenOut, UserCreate, UserOut
from paloc_server.sign_in import verify

public = APIRouter(tags=["auth"])
router = APIRouter(tags=["users"])
Id = Path(ge=1, le=2**31 - 1)


@public.post(
    "/auth/login",
    response_model=NewToken,
    summary="Exchange a password for a token",
    responses={429: {"description": "too many failed sign-ins (`Retry-After`)"}},
)
async def login(body: Login, db: DB, request: Request, settings: SettingsDep) -> NewToken:
    guard = request.app.state.sign_in_guard
    address = request.client.host if request.client else "unknown"
    await run_in_threadpool(guard.check, body.username, address)
    user = crud.user_by_name(db, username=body.username)
    if not await run_in_threadpool(verify, user, body.password):
        await run_in_threadpool(guard.failed, body.username, address)
        raise HTTPException(401, "wrong username or password")
    assert user is not None
    await run_in_threadpool(guard.succeeded, body.username)
    crud.rotate_sign_in_tokens(db, user=user, keep=settings.max_sign_in_tokens - 1)
    token, row = crud.issue_token(
        db,
        user=user,
        name="sign-in",
        lifetime=timedelta(hours=settings.sign_in_token_hours),
        sign_in=True,
    )
    db.commit()
    return NewToken(
        token=token, id=row.id, expires_at=row.expires_at, user=UserOut.model_validate(user)
    )


@router.get("/users/me", response_model=UserOut)
def me(user: CurrentUser) -> User:
    return user


@router.get("/users", response_model=list[UserOut], summary="All users (admin)")
def list_users(db: DB, _admin: AdminUser) -> list[User]:
    return crud.all_users(db)


@router.post("/users", response_model=UserOut, status_code=201, summary="Create a user (admin)")
def create_user(body: UserCreate, db: DB, _admin: AdminUser) -> User:
    if crud.user_by_name(db, username=body.username):
        raise HTTPException(409, f"user {body.username} exists")
    user = crud.create_user(db, username=body.username, role=body.role, password=body.password)
    db.commit()
    return user


@router.get(
    "/users/{ident}/tokens", response_model=list[TokenOut], summary="A user's API tokens (admin)"
)
def user_tokens(db: DB, _admin: AdminUser, ident: int = Id) -> list[ApiToken]:
    return crud.tokens_of(db, user_id=ident)


@router.delete(
    "/users/{ident}/tokens",
    status_code=204,
    summary="Revoke every token of a user (admin), e.g. a lost laptop",
)
def revoke_user_tokens(db: DB, _admin: AdminUser, ident: int = Id) -> None:
    if db.get(User, ident) is None:
        raise crud.NotFoundError("user", ident)
    crud.revoke_tokens(db, user_id=ident)
    db.commit()


@router.get("/tokens", response_model=list[TokenOut], summary="Your API tokens")
def list_tokens(db: DB, user: CurrentUser) -> list[ApiToken]:
    return crud.tokens_of(db, user_id=user.id)


@router.post("/tokens", response_model=NewToken, status_code=201, summary="New API token")
def create_token(body: TokenCreate, db: DB, user: CurrentUser, settings: SettingsDep) -> NewToken:
    days = min(body.expires_days or settings.api_token_days, settings.api_token_days)
    token, row = crud.issue_token(db, user=user, name=body.name, lifetime=timedelta(days=days))
    db.commit()
    return NewToken(
        token=token, id=row.id, expires_at=row.expires_at, user=UserOut.model_validate(user)
    )


@router.delete(
    "/tokens/{token_id}", status_code=204, summary="Revoke a token (your own; an admin any)"
)
def revoke_token(
    db: DB, user: CurrentUser, token_id: Annotated[int, Path(ge=1, le=2**31 - 1)]
) -> None:
    row = db.get(ApiToken, token_id)
    if row is None or (row.user_id != user.id and user.role != "admin"):
        raise HTTPException(404, f"token {token_id} not found")
    row.revoked = True
    db.commit()
