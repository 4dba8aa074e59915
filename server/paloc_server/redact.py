"""Error text as users may see it: one line, with server paths replaced by the names the user
knows (their upload's file name), so a message never shows where the server keeps files."""

from __future__ import annotations

import re
from collections.abc import Iterable, Mapping
from pathlib import Path
from typing import Any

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


def redact_document(
    value: Any, names: Mapping[str | Path, str], roots: Iterable[str | Path] = ()
) -> Any:
    """A JSON document (a run's ``run.json``) with the server's paths taken out of every
    string: each path of ``names`` replaced by its name (the user's file name), any other
    path under one of ``roots`` by its last component, so the document names files as the
    user knows them and never where the server keeps them (a ROS topic, ``/os1/points``, is
    not a path under a root and stays as it is)."""
    if isinstance(value, dict):
        return {key: redact_document(item, names, roots) for key, item in value.items()}
    if isinstance(value, list):
        return [redact_document(item, names, roots) for item in value]
    if not isinstance(value, str):
        return value
    for path, name in sorted(names.items(), key=lambda item: -len(str(item[0]))):
        value = value.replace(str(path), name)
    for root in sorted({str(r).rstrip("/") for r in roots if str(r).rstrip("/")}, key=len)[::-1]:
        value = re.sub(re.escape(root) + r"/(?:[^\s'\",:]*/)?([^\s/'\",:]*)", r"\1", value)
    return value
