"""``paloc worker`` body: migrate, start the reaper thread, run the huey consumer.

Worker threads only supervise; the computing happens in child processes, so threads are
enough and a thread per concurrent run keeps the supervisor simple.
"""

from __future__ import annotations

import logging
import threading

from paloc.jobs.context import job_context
from paloc.jobs.reaper import start_reaper
from paloc_server.db import migrate


def run_consumer(workers: int = 1) -> None:
    logging.basicConfig(level=logging.INFO, format="%(asctime)s %(name)s %(message)s")
    ctx = job_context()
    migrate(ctx.engine, ctx.settings)
    from paloc.jobs.tasks import huey

    stop = threading.Event()
    start_reaper(stop)
    consumer = huey.create_consumer(workers=workers, worker_type="thread", periodic=False,
                                    initial_delay=0.05, backoff=1.15, max_delay=0.5)
    try:
        consumer.run()
    finally:
        stop.set()
