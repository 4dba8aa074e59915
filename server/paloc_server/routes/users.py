"""Sign-in, the current user, users (admin) and API tokens."""

from __future__ import annotations

from fastapi import APIRouter, HTTPException
from sqlalchemy import select

from paloc_server import crud
from paloc_server.auth import DB, AdminUser, CurrentUser, check_password, issue_token
from paloc_server.models import ApiToken, User
from paloc_server.schemas import Login, NewToken, TokenCreate, TokenOut, UserCreate, UserOut

public = APIRouter(tags=["auth"])
router = APIRouter(tags=["users"])


@public.post("/auth/login", response_model=NewToken, summary="Exchange a password for a token")
def login(body: Login, db: DB) -> NewToken:
    user = crud.user_by_name(db, body.username)
    if user is None or not check_password(body.password, user.password_hash):
        raise HTTPException(401, "wrong username or password")
    token = issue_token(db, user, "sign-in")
    db.commit()
    row = db.scalar(select(ApiToken).where(ApiToken.user_id == user.id)
                    .order_by(ApiToken.id.desc()))
    return NewToken(token=token, id=row.id, user=UserOut.model_validate(user))


@router.get("/users/me", response_model=UserOut)
def me(user: CurrentUser) -> User:
    return user


@router.get("/users", response_model=list[UserOut], summary="All users (admin)")
def list_users(db: DB, _admin: AdminUser) -> list[User]:
    return list(db.scalars(select(User).order_by(User.id)))


@router.post("/users", response_model=UserOut, status_code=201, summary="Create a user (admin)")
def create_user(body: UserCreate, db: DB, _admin: AdminUser) -> User:
    if crud.user_by_name(db, body.username):
        raise HTTPException(409, f"user {body.username} exists")
    user = crud.create_user(db, body.username, body.role, body.password)
    db.commit()
    return user


@router.get("/tokens", response_model=list[TokenOut], summary="Your API tokens")
def list_tokens(db: DB, user: CurrentUser) -> list[ApiToken]:
    return list(db.scalars(select(ApiToken).where(ApiToken.user_id == user.id)))


@router.post("/tokens", response_model=NewToken, status_code=201, summary="New API token")
def create_token(body: TokenCreate, db: DB, user: CurrentUser) -> NewToken:
    token = issue_token(db, user, body.name)
    db.commit()
    row = db.scalar(select(ApiToken).where(ApiToken.user_id == user.id)
                    .order_by(ApiToken.id.desc()))
    return NewToken(token=token, id=row.id, user=UserOut.model_validate(user))


@router.delete("/tokens/{token_id}", status_code=204, summary="Revoke a token")
def revoke_token(token_id: int, db: DB, user: CurrentUser) -> None:
    row = db.get(ApiToken, token_id) if token_id < 2**31 else None
    if row is None or row.user_id != user.id:
        raise HTTPException(404, f"token {token_id} not found")
    row.revoked = True
    db.commit()
