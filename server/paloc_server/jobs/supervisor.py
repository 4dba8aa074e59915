"""The embedded worker of ``paloc serve``, kept alive: restarted with back-off when it dies,
its runs handed back at once (it is our child, so we know it is dead), and told to stop when
serve itself dies (``PR_SET_PDEATHSIG``, set up by the worker from ``PALOC_PARENT_PID``).
"""

from __future__ import annotations

import logging
import os
import signal
import socket
import subprocess
import threading
import time
from collections.abc import Callable

from paloc_server.jobs.parent import PARENT_ENV

log = logging.getLogger("paloc.serve")
FIRST_BACKOFF_S = 0.5
HEALTHY_AFTER_S = 60.0  # a worker that lived this long restarts without back-off
STOP_GRACE_S = 10.0


class WorkerSupervisor:
    """Runs ``command`` in a child process until ``stop()``, restarting it when it exits."""

    def __init__(
        self,
        command: list[str],
        env: dict[str, str],
        max_backoff_s: float,
        on_death: Callable[[str], None],
    ):
        self.command = command
        self.env = {**env, PARENT_ENV: str(os.getpid())}
        self.max_backoff_s = max_backoff_s
        self.on_death = on_death  # called with the dead worker's name (host:pid)
        self.proc: subprocess.Popen | None = None
        self.restarts = 0
        self._stop = threading.Event()
        # the thread that starts the worker must outlive it: PDEATHSIG follows the thread
        self._thread = threading.Thread(target=self._loop, name="paloc-supervisor", daemon=True)

    def start(self) -> None:
        self._thread.start()

    def _loop(self) -> None:
        backoff = FIRST_BACKOFF_S
        while not self._stop.is_set():
            started = time.monotonic()
            self.proc = subprocess.Popen(self.command, env=self.env)
            while self.proc.poll() is None and not self._stop.wait(0.2):
                pass
            if self._stop.is_set():
                return
            name = f"{socket.gethostname()}:{self.proc.pid}"
            if time.monotonic() - started >= HEALTHY_AFTER_S:
                backoff = FIRST_BACKOFF_S
            log.warning(
                "embedded worker %s exited with %s; restarting in %.1f s",
                name,
                self.proc.returncode,
                backoff,
            )
            try:
                self.on_death(name)
            except Exception:  # the reaper still recovers its runs after the lease expires
                log.exception("could not hand back the runs of worker %s", name)
            if self._stop.wait(backoff):
                return
            backoff = min(backoff * 2, self.max_backoff_s)
            self.restarts += 1

    def stop(self) -> None:
        """SIGTERM (the worker hands its runs back), SIGKILL after a grace period."""
        self._stop.set()
        self._thread.join(1.0)
        proc = self.proc
        if proc is None or proc.poll() is not None:
            return
        proc.send_signal(signal.SIGTERM)
        try:
            proc.wait(STOP_GRACE_S)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()


def hand_back_runs(worker: str) -> None:
    """``on_death`` for serve: release the dead worker's runs and enqueue them again."""
    from paloc_server.jobs.context import job_context
    from paloc_server.jobs.reaper import enqueue_all, release_worker
    from paloc_server.jobs.registry import forget

    with job_context().sessions() as db:
        ids = release_worker(db, worker)
        forget(db, worker)
    enqueue_all(ids)
    if ids:
        log.warning("runs %s of worker %s re-queued", ids, worker)
