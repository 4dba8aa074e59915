"""Huey task definitions. Importing this module binds them to the configured queue."""

from __future__ import annotations

from huey.signals import SIGNAL_INTERRUPTED

from paloc.jobs.queue import make_huey
from paloc_server.config import get_settings

huey = make_huey(get_settings())


@huey.task()
def process_run(run_id: int) -> None:
    from paloc.jobs.runner import execute

    execute(run_id)


@huey.signal(SIGNAL_INTERRUPTED)
def _release_interrupted(signal: str, task, *_args, **_kwargs) -> None:  # type: ignore[no-untyped-def]
    """A graceful shutdown interrupted a run: hand it back at once instead of waiting for
    the reaper to notice the missing heartbeat."""
    from paloc.jobs.runner import release_interrupted

    if task.name.endswith("process_run") and task.args:
        release_interrupted(int(task.args[0]))


def enqueue(run_id: int) -> None:
    process_run(run_id)
