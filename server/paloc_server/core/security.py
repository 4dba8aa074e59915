"""API tokens and passwords. Only hashes are stored: sha256 for random tokens, scrypt for
passwords. Every token expires (``issue_token`` sets when)."""

from __future__ import annotations

import hashlib
import hmac
import secrets
from datetime import timedelta

from sqlalchemy.orm import Session

from paloc_server.models import ApiToken, User, utcnow

TOKEN_PREFIX = "paloc_"


def hash_token(token: str) -> str:
    return hashlib.sha256(token.encode()).hexdigest()


def new_token() -> str:
    return TOKEN_PREFIX + secrets.token_urlsafe(32)


def hash_password(password: str) -> str:
    salt = secrets.token_bytes(16)
    digest = hashlib.scrypt(password.encode(), salt=salt, n=2**14, r=8, p=1)
    return f"scrypt${salt.hex()}${digest.hex()}"


def check_password(password: str, stored: str | None) -> bool:
    if not stored or not stored.startswith("scrypt$"):
        return False
    _, salt, digest = stored.split("$")
    candidate = hashlib.scrypt(password.encode(), salt=bytes.fromhex(salt), n=2**14, r=8, p=1)
    return hmac.compare_digest(candidate.hex(), digest)


def issue_token(
    db: Session, user: User, name: str, lifetime: timedelta, sign_in: bool = False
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
