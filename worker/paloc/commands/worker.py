"""``paloc worker``: a job worker against the service database, queue and storage."""

from __future__ import annotations

import os
from pathlib import Path
from typing import Annotated

import typer


def worker(
    concurrency: Annotated[int, typer.Option("--concurrency", "-c", help="runs at once")] = 1,
    data_dir: Annotated[Path | None, typer.Option("--data-dir", help="PALOC_DATA_DIR")] = None,
    database_url: Annotated[str | None, typer.Option("--database-url",
                                                     help="PALOC_DATABASE_URL")] = None,
    redis_url: Annotated[str | None, typer.Option("--redis-url", help="PALOC_REDIS_URL")] = None,
    storage_root: Annotated[Path | None, typer.Option("--storage-root",
                                                      help="PALOC_STORAGE_ROOT")] = None,
) -> None:
    """Process queued runs: claim, compute in a child process group, heartbeat, publish."""
    for name, value in (("DATA_DIR", data_dir), ("DATABASE_URL", database_url),
                        ("REDIS_URL", redis_url), ("STORAGE_ROOT", storage_root)):
        if value is not None:
            os.environ[f"PALOC_{name}"] = str(value)
    from paloc.jobs.consumer import run_consumer

    run_consumer(concurrency)
