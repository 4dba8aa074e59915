"""Upload file names as the service keeps them: Unicode NFC, no directories, no NUL or other
control characters, at most 255 bytes of UTF-8 with the extension kept (the extension picks
the reader). The name is only ever shown and used for downloads; no storage path is derived
from it."""

from __future__ import annotations

import unicodedata
from pathlib import PurePosixPath

MAX_BYTES = 255
MAX_SUFFIX_CHARS = 16


def clean_text(text: str) -> str:
    """NFC, without control, format, surrogate or unassigned characters, trimmed."""
    text = unicodedata.normalize("NFC", text)
    return "".join(ch for ch in text if unicodedata.category(ch)[0] != "C").strip()


def _cut_bytes(text: str, limit: int) -> str:
    return text.encode()[: max(limit, 0)].decode(errors="ignore")


def clean_label(text: str, max_bytes: int = MAX_BYTES) -> str:
    return _cut_bytes(clean_text(text), max_bytes).strip()


def clean_filename(name: str, max_bytes: int = MAX_BYTES) -> str:
    """The last path component of ``name``, cleaned and cut to ``max_bytes`` keeping its
    extension; empty if nothing printable is left."""
    base = PurePosixPath(clean_text(name).replace("\\", "/")).name
    suffix = PurePosixPath(base).suffix
    if len(suffix) > MAX_SUFFIX_CHARS:
        suffix = ""
    stem = base[: len(base) - len(suffix)] if suffix else base
    return (_cut_bytes(stem, max_bytes - len(suffix.encode())).rstrip() + suffix).strip()
