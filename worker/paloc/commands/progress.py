"""The progress bar every long-running command shows: done/total, elapsed time and ETA."""

from __future__ import annotations

from typing import Any


def progress_bar(title: str, *extra: Any, console: Any = None) -> Any:
    """A rich ``Progress`` titled ``title``; ``extra`` columns go after the done/total count."""
    from rich.progress import (
        BarColumn,
        MofNCompleteColumn,
        Progress,
        TextColumn,
        TimeElapsedColumn,
        TimeRemainingColumn,
    )

    return Progress(
        TextColumn(title),
        BarColumn(),
        MofNCompleteColumn(),
        *extra,
        TimeElapsedColumn(),
        TextColumn("ETA"),
        TimeRemainingColumn(),
        console=console,
    )
