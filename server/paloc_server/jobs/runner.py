"""Executes one run under a lease: child process group, heartbeat, cancel, retry, publish.

The supervisor (a huey worker thread) claims the run, starts ``paloc_server.jobs.compute`` in a new
session (its own process group), and every tick reads the child's progress, refreshes the
heartbeat and checks the cancel flag. Cancel, a lost lease or the attempt's wall-time limit
(``paloc_server.jobs.time_limit``) kills the whole group. A crash
is retried up to ``max_attempts`` if it is transient (``paloc_server.jobs.failures``); a permanent
failure (bad input, an engine error on that input) fails the run at once.
"""

from __future__ import annotations

import contextlib
import logging
import os
import shutil
import signal
import socket
import subprocess
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from sqlalchemy.orm import Session

from paloc_server import crud
from paloc_server.jobs.context import JobContext, job_context
from paloc_server.jobs.failures import exit_reason
from paloc_server.jobs.jsonfile import read_json, write_json
from paloc_server.jobs.outputs import store_outputs
from paloc_server.jobs.time_limit import TimeLimit, run_time_limit
from paloc_server.models import PriorMap, Run, Sequence
from paloc_server.services.run_quality import quality_fields, read_report

log = logging.getLogger("paloc.jobs")
Requeue = Callable[[int], None]  # puts a run id back on the queue (``tasks.enqueue``)
TICK_S = 0.25
_computing: dict[int, subprocess.Popen] = {}  # run id -> compute process, in this worker
# runs being handed back at shutdown: their compute process is killed on purpose, so its exit
# is not the run's failure (the hand-back records the attempt as lost)
_releasing: set[int] = set()
KILL_GRACE_S = 2.0


def worker_name() -> str:
    return f"{socket.gethostname()}:{os.getpid()}"


def kill_group(proc: subprocess.Popen) -> None:
    """SIGTERM the child's process group, SIGKILL it after a grace period."""
    for sig, wait in ((signal.SIGTERM, KILL_GRACE_S), (signal.SIGKILL, 5.0)):
        try:
            os.killpg(proc.pid, sig)
        except ProcessLookupError:
            break
        try:
            proc.wait(wait)
            break
        except subprocess.TimeoutExpired:
            continue
    with contextlib.suppress(ProcessLookupError):  # stragglers that outlived the leader
        os.killpg(proc.pid, signal.SIGKILL)


def with_eta(progress: dict[str, Any] | None) -> dict[str, Any] | None:
    """Add an ETA from frames done/total and the time spent in the current stage."""
    if not progress:
        return progress
    done, total = progress.get("frames_done"), progress.get("frames_total")
    elapsed = progress.get("stage_elapsed_s")
    if done and total and elapsed and 0 < done <= total:
        progress["eta_s"] = round(elapsed / done * (total - done), 1)
    return progress


def _prepare(ctx: JobContext, run_id: int, attempt: int) -> tuple[Path, TimeLimit]:
    with ctx.sessions() as db:
        run = db.get(Run, run_id)
        sequence = db.get(Sequence, run.sequence_id)
        prior_map = db.get(PriorMap, run.map_id)
        limit = run_time_limit(ctx.settings, sequence.info)
        work = ctx.storage.work_dir(run_id, attempt)
        shutil.rmtree(work, ignore_errors=True)
        work.mkdir(parents=True)
        write_json(
            work / "job.json",
            {
                "run_id": run_id,
                "attempt": attempt,
                "engine": ctx.settings.engine,
                "bag": str(ctx.storage.path(sequence.storage_key)),
                "map": str(ctx.storage.path(prior_map.storage_key)),
                "bag_name": sequence.filename,
                "map_name": prior_map.filename,
                "storage_root": str(ctx.storage.root.resolve()),
                "preset": run.preset,
                "overrides": run.overrides,
                "initial_pose": run.initial_pose,
            },
        )
    return work, limit


def _spawn(work: Path) -> subprocess.Popen:
    with open(work / "log.txt", "ab") as logfile:
        return subprocess.Popen(
            [sys.executable, "-m", "paloc_server.jobs.compute", str(work), str(os.getpid())],
            stdout=logfile,
            stderr=subprocess.STDOUT,
            stdin=subprocess.DEVNULL,
            start_new_session=True,
            cwd=work,
        )


def _supervise(
    ctx: JobContext,
    run_id: int,
    attempt: int,
    proc: subprocess.Popen,
    work: Path,
    limit: TimeLimit,
) -> str:
    """Wait for the child; returns 'exited', 'cancelled', 'lost' or 'timeout'."""
    last_beat = 0.0
    deadline = time.monotonic() + limit.seconds
    while True:
        if proc.poll() is not None:
            return "exited"
        if time.monotonic() > deadline:
            kill_group(proc)
            return "timeout"
        with ctx.sessions() as db:
            flag = crud.cancel_requested(db, run_id=run_id, attempt=attempt)
            if flag is None:
                kill_group(proc)
                return "lost"
            if flag:
                kill_group(proc)
                return "cancelled"
            if time.monotonic() - last_beat >= ctx.settings.heartbeat_seconds:
                last_beat = time.monotonic()
                progress = with_eta(read_json(work / "progress.json"))
                if not crud.heartbeat(
                    db, run_id=run_id, attempt=attempt, progress=progress, pid=proc.pid
                ):
                    kill_group(proc)
                    return "lost"
        time.sleep(TICK_S)


def _store_log(ctx: JobContext, work: Path) -> str | None:
    path = work / "log.txt"
    return ctx.storage.put_file(path, suffix=".txt")[0] if path.exists() else None


@dataclass
class _Ending:
    """The attempt being concluded, with what every write of its end names."""

    run_id: int
    attempt: int
    log_key: str | None
    progress: dict[str, Any] | None

    def finish(
        self, db: Session, state: str, error: str | None, stage: str, result: Any = None
    ) -> bool:
        """The run's final state (``crud.finish_run``); False when the lease was lost."""
        return crud.finish_run(
            db,
            run_id=self.run_id,
            attempt=self.attempt,
            state=state,
            error=error,
            progress={**(self.progress or {}), "stage": stage},
            result=result,
        )

    def end(self, db: Session, outcome: str, error: str | None) -> None:
        """The attempt's outcome, with its log."""
        crud.end_attempt(
            db,
            run_id=self.run_id,
            attempt=self.attempt,
            outcome=outcome,
            error=error,
            log_key=self.log_key,
        )


def _conclude(
    ctx: JobContext,
    run_id: int,
    attempt: int,
    outcome: str,
    work: Path,
    returncode: int | None,
    requeue: Requeue,
    limit: TimeLimit,
) -> None:
    ending = _Ending(run_id, attempt, _store_log(ctx, work), read_json(work / "progress.json"))
    with ctx.sessions() as db:
        if outcome == "timeout":  # it would take as long again: no retry
            reason = limit.reason()
            if ending.finish(db, "failed", reason, "failed"):
                ending.end(db, "failed", reason)
            db.commit()
            return
        if outcome == "lost":
            ending.end(db, "lost", "lease lost")
            db.commit()
            return
        if outcome == "cancelled":
            ending.finish(db, "cancelled", "cancelled by request", "cancelled")
            ending.end(db, "cancelled", None)
            db.commit()
            return
        if returncode == 0:
            try:
                artifacts = store_outputs(ctx.storage, work / "out", run_id, attempt)
            except ValueError as error:  # the engine wrote no trajectory: it will not again
                returncode, failure = 1, {"kind": "permanent", "message": str(error)}
            else:
                verdict = quality_fields(read_report(work / "out" / "run.json"))
                if ending.finish(db, "succeeded", None, "done", verdict):
                    db.add_all(artifacts)
                    ending.end(db, "succeeded", None)
                db.commit()
                return
        else:
            failure = read_json(work / "error.json") or {
                "kind": "transient",
                "message": exit_reason(returncode),
            }
        run = db.get(Run, run_id)
        retry = failure["kind"] == "transient" and attempt < run.max_attempts
        state = "queued" if retry else "failed"
        held = ending.finish(db, state, failure["message"], state)
        if held:
            ending.end(db, "failed", failure["message"])
        retry = retry and held
        db.commit()
    if retry:
        requeue(run_id)


def execute(run_id: int, requeue: Requeue) -> str | None:
    """Compute ``run_id`` if it can be claimed; returns the outcome, or None if not claimed.
    A transient failure with attempts left is handed to ``requeue``."""
    ctx = job_context()
    with ctx.sessions() as db:
        attempt = crud.claim_run(db, run_id=run_id, worker=worker_name())
    if attempt is None:
        return None
    log.info("run %s attempt %s started", run_id, attempt)
    work, limit = _prepare(ctx, run_id, attempt)
    proc = _spawn(work)
    _computing[run_id] = proc
    try:
        outcome = _supervise(ctx, run_id, attempt, proc, work, limit)
    except BaseException:
        kill_group(proc)
        raise
    finally:
        _computing.pop(run_id, None)
    if run_id in _releasing:  # killed by the hand-back, which concludes the attempt
        _releasing.discard(run_id)
        log.info("run %s attempt %s: handed back at shutdown", run_id, attempt)
        return "lost"
    _conclude(ctx, run_id, attempt, outcome, work, proc.returncode, requeue, limit)
    ctx.storage.remove_work_dir(work)  # outputs and log are in storage now
    log.info("run %s attempt %s: %s (exit %s)", run_id, attempt, outcome, proc.returncode)
    return outcome


def release_interrupted(run_id: int, requeue: Requeue) -> None:
    """Hand a run this process was computing back to the queue (immediate shutdown) through
    ``requeue``. Its compute process is killed first: the worker may take a while to exit, and
    the attempt must not go on computing (or finish) after the run was handed back."""
    _releasing.add(run_id)  # before the kill: the supervising thread must not conclude it
    proc = _computing.pop(run_id, None)
    if proc is not None:
        kill_group(proc)
    ctx = job_context()
    with ctx.sessions() as db:
        run = db.get(Run, run_id)
        if run is None or run.state != "running" or run.worker != worker_name():
            return
        attempt = run.attempt
        if not crud.finish_run(
            db, run_id=run_id, attempt=attempt, state="queued", error="worker shut down; re-queued"
        ):
            db.rollback()
            return
        crud.end_attempt(
            db, run_id=run_id, attempt=attempt, outcome="lost", error="worker shut down"
        )
        db.commit()
    requeue(run_id)
