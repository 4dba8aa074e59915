"""Worker liveness for container health checks: a file touched after every good check.

A worker serves no HTTP, so its health is "this process is alive and can reach the database
and the queue". A daemon thread checks both every ``reaper_seconds`` and touches
``PALOC_WORKER_HEALTH_FILE``; ``paloc worker --healthcheck`` (the compose health check) passes
while the file is fresh. A hung process, a lost database or Redis all let the file go stale.
"""

from __future__ import annotations

import logging
import os
import threading
import time
from pathlib import Path

from sqlalchemy import text

from paloc_server.core.config import Settings

log = logging.getLogger("paloc.jobs")
MISSED_CHECKS = 3  # stale after this many periods without a good check
SLACK_S = 2.0


def max_age_s(settings: Settings) -> float:
    return MISSED_CHECKS * settings.reaper_seconds + SLACK_S


def check_once() -> None:
    """Raise unless the database answers and the queue can be read."""
    from paloc_server.jobs.context import job_context
    from paloc_server.jobs.tasks import get_huey

    with job_context().engine.connect() as connection:
        connection.execute(text("SELECT 1"))
    get_huey().pending_count()


def touch(path: Path) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    path.touch()
    os.utime(path)


def start_health(settings: Settings, stop: threading.Event) -> threading.Thread | None:
    """Touch the health file after every good check until ``stop``; None without a file."""
    path = settings.worker_health_file
    if path is None:
        return None

    def loop() -> None:
        while True:
            try:
                check_once()
                touch(path)
            except Exception as error:  # report and let the file go stale
                log.warning("health check failed: %s", error)
            if stop.wait(settings.reaper_seconds):
                return

    thread = threading.Thread(target=loop, name="paloc-health", daemon=True)
    thread.start()
    return thread


def is_healthy(settings: Settings, now: float | None = None) -> tuple[bool, str]:
    """(healthy, one-line reason) from the health file's age."""
    path = settings.worker_health_file
    if path is None:
        return False, "PALOC_WORKER_HEALTH_FILE is not set"
    try:
        age = (now or time.time()) - path.stat().st_mtime
    except FileNotFoundError:
        return False, f"{path}: no health check has passed yet"
    limit = max_age_s(settings)
    if age > limit:
        return False, f"{path}: last good check {age:.1f} s ago (limit {limit:.1f} s)"
    return True, f"ok: last good check {age:.1f} s ago"
