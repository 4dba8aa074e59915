"""``paloc worker`` body: migrate, start the reaper, health and registry threads, run the huey
consumer.

Worker threads only supervise; the computing happens in child processes, so threads are
enough and a thread per concurrent run keeps the supervisor simple.
"""

from __future__ import annotations

import os
import threading

from paloc_server.core.db import migrate
from paloc_server.core.logs import configure_logging
from paloc_server.core.parent import die_with_supervisor
from paloc_server.jobs.context import job_context
from paloc_server.jobs.health import start_health
from paloc_server.jobs.reaper import start_reaper
from paloc_server.jobs.registry import start_registry
from paloc_server.jobs.runner import worker_name
from paloc_server.jobs.tasks import get_huey


def run_consumer(workers: int | None = None) -> None:
    """Consume runs until stopped; ``workers`` defaults to ``PALOC_WORKER_CONCURRENCY``."""
    die_with_supervisor()
    ctx = job_context()
    configure_logging(ctx.settings)
    migrate(ctx.engine, ctx.settings)
    # the engine caches each prior map's structure (paloc.engine.map_cache); by default in the
    # storage every worker shares, so a map is built once per deployment, not once per worker
    cache = ctx.settings.map_cache or str(ctx.settings.storage_path / "map-cache")
    os.environ["PALOC_MAP_CACHE"] = cache
    huey = get_huey()
    slots = workers or ctx.settings.worker_concurrency
    stop = threading.Event()
    start_reaper(stop, ctx)
    start_health(ctx.settings, stop)
    registry = start_registry(
        ctx.sessions, worker_name(), os.getpid(), slots, ctx.settings.reaper_seconds, stop
    )
    consumer = huey.create_consumer(
        workers=slots,
        worker_type="thread",
        periodic=False,
        initial_delay=0.05,
        backoff=1.15,
        max_delay=0.5,
    )
    try:
        consumer.run()
    finally:
        stop.set()
        registry.join(5)  # its last act removes this worker from the registry
