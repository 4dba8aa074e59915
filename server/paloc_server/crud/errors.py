"""What a database operation refuses, as the API reports it: not found (404), forbidden
(403), conflict (409). Defined with the operations, so nothing below the API needs it."""

from __future__ import annotations


class NotFoundError(Exception):
    def __init__(self, kind: str, ident: object):
        self.kind = kind
        super().__init__(f"{kind} {ident} not found")


class ForbiddenError(Exception):
    """The caller may see the resource but not change it."""


class ConflictError(Exception):
    """The change clashes with what exists (409), e.g. a name already taken."""
