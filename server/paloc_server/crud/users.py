"""Users and their API tokens."""

from __future__ import annotations

from datetime import timedelta

from sqlalchemy import delete, or_, select, update
from sqlalchemy.orm import Session

from paloc_server.core.security import hash_password, hash_token, new_token
from paloc_server.models import ApiToken, User, utcnow


def create_user(
    db: Session, *, username: str, role: str = "member", password: str | None = None
) -> User:
    if role not in ("admin", "member"):
        raise ValueError(f"role must be admin or member, not {role!r}")
    user = User(
        username=username, role=role, password_hash=hash_password(password) if password else None
    )
    db.add(user)
    db.flush()
    return user


def user_by_name(db: Session, *, username: str) -> User | None:
    return db.scalar(select(User).where(User.username == username))


def all_users(db: Session) -> list[User]:
    return list(db.scalars(select(User).order_by(User.id)))


def issue_token(
    db: Session, *, user: User, name: str, lifetime: timedelta, sign_in: bool = False
) -> tuple[str, ApiToken]:
    """Create a token for ``user`` that expires after ``lifetime``; the plain value is returned
    once (with its row) and never stored."""
    token = new_token()
    row = ApiToken(
        user_id=user.id,
        name=name,
        token_hash=hash_token(token),
        sign_in=sign_in,
        expires_at=utcnow() + lifetime,
    )
    db.add(row)
    db.flush()
    return token, row


def find_token(db: Session, *, plain: str) -> tuple[ApiToken, User] | None:
    """The unrevoked token whose value is ``plain`` (expired or not), with its user."""
    row = db.execute(
        select(ApiToken, User)
        .join(User, User.id == ApiToken.user_id)
        .where(ApiToken.token_hash == hash_token(plain), ~ApiToken.revoked)
    ).first()
    return None if row is None else (row[0], row[1])


def tokens_of(db: Session, *, user_id: int) -> list[ApiToken]:
    """A user's API tokens, revoked and expired ones included, oldest first."""
    return list(
        db.scalars(select(ApiToken).where(ApiToken.user_id == user_id).order_by(ApiToken.id))
    )


def revoke_tokens(db: Session, *, user_id: int) -> int:
    """Revoke every token of a user (a lost laptop, a leaked CI secret); how many were live."""
    return db.execute(
        update(ApiToken).where(ApiToken.user_id == user_id, ~ApiToken.revoked).values(revoked=True)
    ).rowcount


def rotate_sign_in_tokens(db: Session, *, user: User, keep: int) -> None:
    """Sign-in does not grow the token list: expired or revoked sign-in tokens, and the
    oldest live ones beyond ``keep``, are deleted (which revokes them)."""
    mine = (ApiToken.user_id == user.id, ApiToken.sign_in)
    db.execute(
        delete(ApiToken).where(*mine, or_(ApiToken.revoked, ApiToken.expires_at <= utcnow()))
    )
    live = db.scalars(select(ApiToken.id).where(*mine).order_by(ApiToken.id.desc())).all()
    if len(live) > keep:
        db.execute(delete(ApiToken).where(ApiToken.id.in_(live[keep:])))
