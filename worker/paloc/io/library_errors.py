"""The first line of a third-party library's error, for a one-line ``InputFileError``."""

from __future__ import annotations


def first_line(err: BaseException) -> str:
    """The first line of a library's error (libE57 appends a multi-line debug dump)."""
    return next((ln.strip() for ln in str(err).splitlines() if ln.strip()), type(err).__name__)
