"""The computing child process: ``python -m paloc_server.jobs.compute WORK_DIR PARENT_PID``.

It runs in its own process group (so cancel can kill it and anything it spawned), dies with
its supervisor (PR_SET_PDEATHSIG plus a parent check in the cancel hook), reads ``job.json``,
calls the engine, and reports through ``progress.json`` and ``error.json``. It never touches
the database: only the supervisor, which holds the lease, may publish results.
"""

from __future__ import annotations

import importlib
import os
import sys
import time
import traceback
from pathlib import Path
from typing import Any

from paloc.core.pose import initial_pose_matrix
from paloc.errors import PalocError
from paloc_server.core.parent import die_with_parent
from paloc_server.jobs.failures import classify, describe
from paloc_server.jobs.jsonfile import read_json, write_json
from paloc_server.redact import user_message


class Reporter:
    """Progress callback ``(done, total)`` for the engine; rate-limited atomic writes."""

    def __init__(self, path: Path, parent_pid: int):
        self.path = path
        self.parent_pid = parent_pid
        self.last = 0.0
        self.stage_started = time.monotonic()
        self.state: dict[str, Any] = {"stage": "loading"}
        write_json(path, self.state)

    def __call__(self, done: int, total: int) -> None:
        now = time.monotonic()
        if self.state["stage"] != "localizing":
            self.state["stage"] = "localizing"
            self.stage_started = now
        self.state.update(
            frames_done=int(done),
            frames_total=int(total),
            stage_elapsed_s=round(now - self.stage_started, 3),
        )
        if now - self.last >= 0.2 or done >= total:
            self.last = now
            write_json(self.path, self.state)

    def cancelled(self) -> bool:
        """The engine's cancel check: stop when the supervisor is gone."""
        return os.getppid() != self.parent_pid


def _load_engine(spec: str) -> Any:
    module, _, name = spec.partition(":")
    return getattr(importlib.import_module(module), name or "run")


def main(work: Path, parent_pid: int) -> int:
    die_with_parent(parent_pid)
    job = read_json(work / "job.json")
    if job is None:
        write_json(work / "error.json", {"kind": "transient", "message": "job.json missing"})
        return 1
    reporter = Reporter(work / "progress.json", parent_pid)
    out = work / "out"
    out.mkdir(exist_ok=True)
    try:
        from paloc.engine.config_loader import load_config

        config = load_config(preset=job["preset"] or None, overrides=job["overrides"])
        engine = _load_engine(job["engine"])
        engine(
            Path(job["bag"]),
            Path(job["map"]),
            out,
            config,
            initial_pose=initial_pose_matrix(job["initial_pose"]),
            progress=reporter,
            cancel=reporter.cancelled,
        )
    except BaseException as error:  # noqa: BLE001 - reported to the supervisor, then exit
        if not isinstance(error, PalocError):
            traceback.print_exc()  # into the run log; the run shows one line
        names = {
            job["bag"]: job.get("bag_name", "the sequence"),
            job["map"]: job.get("map_name", "the map"),
            str(work): "the work directory",
        }
        message = user_message(describe(error), names, [job.get("storage_root", work)])
        write_json(work / "error.json", {"kind": classify(error), "message": message})
        return 2 if isinstance(error, PalocError) else 1
    reporter.state["stage"] = "recording"
    write_json(work / "progress.json", reporter.state)
    _record_scene(out, Path(job["map"]))
    reporter.state["stage"] = "done"
    write_json(work / "progress.json", reporter.state)
    return 0


SCENE_CEILING_M = 1.0  # map points this far above the highest pose are left out of the scene


def _record_scene(out: Path, map_path: Path) -> None:
    """The 3D viewer's recording (``scene.viser``); a failure here keeps the run's results.
    The ceiling keeps a room's roof and upper walls from hiding the trajectory."""
    try:
        from paloc.viewer.recording import record_scene
        from paloc.viewer.scene_options import SceneOptions

        record_scene(
            out,
            out / "scene.viser",
            map_path=map_path,
            options=SceneOptions(ceiling=SCENE_CEILING_M),
        )
    except Exception:  # noqa: BLE001 - the trajectory is the result; the scene is a view of it
        traceback.print_exc()
        (out / "scene.viser.partial").unlink(missing_ok=True)


if __name__ == "__main__":
    sys.exit(main(Path(sys.argv[1]), int(sys.argv[2])))
