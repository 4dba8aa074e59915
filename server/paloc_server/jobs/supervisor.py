"""The embedded worker of ``paloc serve``, kept alive: restarted with back-off when it dies,
its runs handed back at once (it is our child, so we know it is dead), and told to stop when
serve itself dies (``PR_SET_PDEATHSIG``, set up by the worker from ``PALOC_PARENT_PID``).

A worker that is alive but makes no progress (stopped with SIGSTOP, frozen, deadlocked) is
replaced too: its row in the worker registry stops being refreshed, and once it is older than
``stuck_after_s`` (shorter than a run's lease, ``PALOC_STALE_AFTER_SECONDS``) the supervisor
kills it with SIGKILL, which takes its compute processes along (``PR_SET_PDEATHSIG``), hands
its runs back under the retry policy and starts a new worker.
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

from paloc_server.core.config import Settings
from paloc_server.core.parent import PARENT_ENV

log = logging.getLogger("paloc.serve")
FIRST_BACKOFF_S = 0.5
HEALTHY_AFTER_S = 60.0  # a worker that lived this long restarts without back-off
STOP_GRACE_S = 10.0
CHECK_S = 0.5  # how often the worker's progress is checked


class WorkerSupervisor:
    """Runs ``command`` in a child process until ``stop()``, restarting it when it exits."""

    def __init__(
        self,
        command: list[str],
        env: dict[str, str],
        max_backoff_s: float,
        on_death: Callable[[str], None],
        silence: Callable[[str], float | None] | None = None,
        stuck_after_s: float = float("inf"),
    ):
        self.command = command
        self.env = {**env, PARENT_ENV: str(os.getpid())}
        self.max_backoff_s = max_backoff_s
        self.on_death = on_death  # called with the dead worker's name (host:pid)
        # seconds since the worker (host:pid) last showed progress, None if not known yet
        self.silence = silence
        self.stuck_after_s = stuck_after_s
        self.replaced_stuck = 0
        self._checked = 0.0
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
            name = f"{socket.gethostname()}:{self.proc.pid}"
            while self.proc.poll() is None and not self._stop.wait(0.2):
                if self._stuck(name):
                    self.proc.kill()  # SIGKILL: a stopped process cannot handle SIGTERM
                    self.proc.wait()
                    self.replaced_stuck += 1
                    break
            if self._stop.is_set():
                return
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

    def _stuck(self, name: str) -> bool:
        """True when the worker has shown no progress for ``stuck_after_s``; checked at most
        every ``CHECK_S``. A worker not seen yet (still starting) is not judged."""
        now = time.monotonic()
        if self.silence is None or now - self._checked < CHECK_S:
            return False
        self._checked = now
        try:
            silent = self.silence(name)
        except Exception as error:  # the database being away is not the worker's fault
            log.warning("could not check embedded worker %s: %s", name, error)
            return False
        if silent is None or silent <= self.stuck_after_s:
            return False
        log.warning(
            "embedded worker %s made no progress for %.1f s (stopped or hung); killing it",
            name,
            silent,
        )
        return True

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
    from paloc_server import crud
    from paloc_server.jobs.context import job_context
    from paloc_server.jobs.reaper import enqueue_all, release_worker

    with job_context().sessions() as db:
        ids = release_worker(db, worker)
        crud.forget_worker(db, name=worker)
    enqueue_all(ids)
    if ids:
        log.warning("runs %s of worker %s re-queued", ids, worker)


def stuck_after_s(settings: Settings) -> float:
    """How long a worker may go without refreshing its registry row: a few missed beats, but
    less than a run's lease, so it is replaced before its runs would be reaped anyway."""
    from paloc_server.jobs.registry import alive_after_s

    return max(
        min(alive_after_s(settings.reaper_seconds), settings.stale_after_seconds),
        2 * settings.reaper_seconds + 1,
    )


def worker_silence_s(worker: str) -> float | None:
    """``silence`` for serve: seconds since ``worker`` last refreshed its registry row (every
    ``PALOC_REAPER_SECONDS``), None before its first beat."""
    from paloc_server import crud
    from paloc_server.jobs.context import job_context
    from paloc_server.models import utcnow

    with job_context().sessions() as db:
        seen = crud.worker_seen_at(db, name=worker)
    return None if seen is None else (utcnow() - seen).total_seconds()
