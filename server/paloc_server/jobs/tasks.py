"""Huey task definitions, bound to the configured queue on first use (``get_huey``), so that
importing this module reads no settings, opens no queue and does not even import huey (the
API imports it at start-up, through the reaper, and answers sooner without).

The runner never imports this module: it is handed ``enqueue`` for its retries and
hand-backs, which keeps the dependency one way (tasks -> runner).
"""

from __future__ import annotations

import threading
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

from paloc_server.core.config import get_settings
from paloc_server.jobs.queue import make_huey
from paloc_server.jobs.runner import execute, release_interrupted

if TYPE_CHECKING:
    from huey.api import Huey, TaskWrapper


def process_run(run_id: int) -> None:
    """The one task: compute a run (the ``runs`` table holds the rest; retries re-enqueue)."""
    execute(run_id, enqueue)


def _release_interrupted(signal: str, task: Any, *_args: Any, **_kwargs: Any) -> None:
    """A graceful shutdown interrupted a run: hand it back at once instead of waiting for
    the reaper to notice the missing heartbeat."""
    if task.name.endswith("process_run") and task.args:
        release_interrupted(int(task.args[0]), enqueue)


@dataclass(frozen=True)
class Queue:
    """The huey instance of this process and its bound task."""

    huey: Huey
    process_run: TaskWrapper


_bound: list[Queue] = []  # at most one, built by the first ``queue()`` of this process
_binding = threading.Lock()  # API request threads may enqueue at the same moment


def queue() -> Queue:
    """This process's queue, built from the settings on first use."""
    from huey.signals import SIGNAL_INTERRUPTED

    with _binding:
        if not _bound:
            huey = make_huey(get_settings())
            task = huey.task()(process_run)
            huey.signal(SIGNAL_INTERRUPTED)(_release_interrupted)
            _bound.append(Queue(huey, task))
        return _bound[0]


def get_huey() -> Huey:
    return queue().huey


def enqueue(run_id: int) -> None:
    queue().process_run(run_id)
