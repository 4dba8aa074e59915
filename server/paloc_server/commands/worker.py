"""``paloc worker``: a job worker against the service database, queue and storage."""

from __future__ import annotations

import os
from pathlib import Path
from typing import Annotated

import typer


def worker(
    concurrency: Annotated[
        int | None,
        typer.Option("--concurrency", "-c", min=1, help="runs at once (PALOC_WORKER_CONCURRENCY)"),
    ] = None,
    data_dir: Annotated[Path | None, typer.Option("--data-dir", help="PALOC_DATA_DIR")] = None,
    database_url: Annotated[
        str | None, typer.Option("--database-url", help="PALOC_DATABASE_URL")
    ] = None,
    redis_url: Annotated[str | None, typer.Option("--redis-url", help="PALOC_REDIS_URL")] = None,
    storage_root: Annotated[
        Path | None, typer.Option("--storage-root", help="PALOC_STORAGE_ROOT")
    ] = None,
    healthcheck: Annotated[
        bool,
        typer.Option(
            "--healthcheck",
            help="exit 0 if a running worker's last database and queue check "
            "is recent (PALOC_WORKER_HEALTH_FILE), else 1",
        ),
    ] = False,
) -> None:
    """Process queued runs: claim, compute in a child process group, heartbeat, publish."""
    for name, value in (
        ("DATA_DIR", data_dir),
        ("DATABASE_URL", database_url),
        ("REDIS_URL", redis_url),
        ("STORAGE_ROOT", storage_root),
    ):
        if value is not None:
            os.environ[f"PALOC_{name}"] = str(value)
    if healthcheck:
        from paloc_server.core.config import get_settings
        from paloc_server.jobs.health import is_healthy

        healthy, reason = is_healthy(get_settings())
        typer.echo(reason, err=not healthy)
        raise typer.Exit(0 if healthy else 1)
    from paloc_server.jobs.consumer import run_consumer

    run_consumer(concurrency)
