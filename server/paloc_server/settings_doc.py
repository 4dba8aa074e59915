"""The settings table of docs/deployment.md, generated from the ``Settings`` model.

The table is written from the field names, defaults and descriptions, and a test compares it
with the document, so a new or changed setting cannot go undocumented. Regenerate with
``python -m paloc_server.settings_doc``.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from paloc_server.core.config import ENV_PREFIX, Settings

START = "<!-- settings:start -->"
END = "<!-- settings:end -->"


def _default(value: Any) -> str:
    if value is None:
        return "unset"
    if value == "":
        return "empty"
    if isinstance(value, Path):
        return f"`{value}`"
    if isinstance(value, list):
        return f"`{value!r}`"
    if isinstance(value, int) and value >= 1024**2 and value % 1024**2 == 0:
        unit = "GiB" if value % 1024**3 == 0 else "MiB"
        return f"`{value}` ({value // 1024 ** (3 if unit == 'GiB' else 2)} {unit})"
    return f"`{value}`"


def settings_table() -> str:
    """One Markdown row per setting: variable, default, meaning."""
    rows = ["| variable | default | meaning |", "| --- | --- | --- |"]
    for name, field in Settings.model_fields.items():
        rows.append(
            f"| `{ENV_PREFIX}{name.upper()}` | {_default(field.default)} | {field.description} |"
        )
    return "\n".join(rows)


def section_of(document: str) -> str:
    """The generated part of ``document``, between the markers."""
    start, end = document.index(START) + len(START), document.index(END)
    return document[start:end].strip()


def main() -> None:
    print(START)
    print(settings_table())
    print(END)


if __name__ == "__main__":
    main()
