"""Error text as users may see it: one line, with server paths replaced by the names the user
knows (their upload's file name), so a message never shows where the server keeps files."""

from __future__ import annotations

import re
from collections.abc import Iterable, Mapping
from pathlib import Path

MAX_CHARS = 1000


def user_message(
    text: str, names: Mapping[str | Path, str], roots: Iterable[str | Path] = ()
) -> str:
    """``text`` with each path of ``names`` replaced by its name, any other path under one
    of ``roots`` by its last component, cut to its first line."""
    for path, name in sorted(names.items(), key=lambda item: -len(str(item[0]))):
        text = text.replace(str(path), name)
    for root in roots:
        text = re.sub(
            re.escape(str(root).rstrip("/")) + r"/(?:[^\s'\",:]*/)?([^\s/'\",:]*)", r"\1", text
        )
    line = next((part.strip() for part in text.splitlines() if part.strip()), "")
    return line[:MAX_CHARS]
