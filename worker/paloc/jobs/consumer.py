"""``paloc worker`` body: migrate, start the reaper and health threads, run the huey consumer.

Worker threads only supervise; the computing happens in child processes, so threads are
enough and a thread per concurrent run keeps the supervisor simple.
"""

from __future__ import annotations

import threading

from paloc.jobs.context import job_context
from paloc.jobs.health import start_health
from paloc.jobs.reaper import start_reaper
from paloc_server.db import migrate
from paloc_server.logs import configure_logging


def run_consumer(workers: int | None = None) -> None:
    """Consume runs until stopped; ``workers`` defaults to ``PALOC_WORKER_CONCURRENCY``."""
    ctx = job_context()
    configure_logging(ctx.settings)
    migrate(ctx.engine, ctx.settings)
    from paloc.jobs.tasks import huey

    stop = threading.Event()
    start_reaper(stop)
    start_health(ctx.settings, stop)
    consumer = huey.create_consumer(
        workers=workers or ctx.settings.worker_concurrency,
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
