"""Password sign-in that cannot be used to guess passwords or user names.

Failed attempts are counted in a moving window per user name and per client address
(``limits``; in Redis when ``PALOC_REDIS_URL`` is set, so every API replica shares the
counts, else in this process). Past either limit the answer is 429 with ``Retry-After``, even
for the right password, until the window frees a slot. An unknown user costs the same scrypt
work as a known one, so the response time does not tell whether a name exists.
"""

from __future__ import annotations

import math
import secrets
import time

from fastapi import HTTPException
from limits import RateLimitItem, RateLimitItemPerSecond
from limits.storage import storage_from_string
from limits.strategies import MovingWindowRateLimiter

from paloc_server.core.config import Settings
from paloc_server.core.security import check_password, hash_password
from paloc_server.models import User

_DECOY_HASH = hash_password(secrets.token_urlsafe(16))  # checked when there is no real hash


class SignInGuard:
    """The per-user and per-address failure limits of one deployment."""

    def __init__(self, settings: Settings):
        storage = storage_from_string(settings.redis_url or "memory://")
        self.limiter = MovingWindowRateLimiter(storage)
        window = settings.sign_in_window_seconds
        self.limits: dict[str, RateLimitItem] = {
            "user": RateLimitItemPerSecond(settings.sign_in_failures_per_user, window),
            "address": RateLimitItemPerSecond(settings.sign_in_failures_per_address, window),
        }
        self.namespace = f"paloc-sign-in:{settings.queue_name}"

    def _keys(self, username: str, address: str) -> dict[str, str]:
        return {"user": username.casefold(), "address": address}

    def check(self, username: str, address: str) -> None:
        """429 with ``Retry-After`` when the user or the address used up its failures."""
        for scope, key in self._keys(username, address).items():
            item = self.limits[scope]
            if not self.limiter.test(item, self.namespace, scope, key):
                reset = self.limiter.get_window_stats(item, self.namespace, scope, key).reset_time
                wait = max(1, math.ceil(reset - time.time()))
                raise HTTPException(
                    429,
                    f"too many failed sign-ins for this {scope}; try again in {wait} s",
                    headers={"Retry-After": str(wait)},
                )

    def succeeded(self, username: str) -> None:
        """A right password clears the user's failures (the address keeps its count)."""
        self.limiter.clear(self.limits["user"], self.namespace, "user", username.casefold())

    def failed(self, username: str, address: str) -> None:
        for scope, key in self._keys(username, address).items():
            self.limiter.hit(self.limits[scope], self.namespace, scope, key)


def verify(user: User | None, password: str) -> bool:
    """The password check, with the same scrypt work whether or not the user (or a password
    for them) exists."""
    stored = user.password_hash if user is not None and user.password_hash else _DECOY_HASH
    matches = check_password(password, stored)
    return matches and stored is not _DECOY_HASH
