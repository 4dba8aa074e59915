"""The trajectory so far, for a viewer that follows a running run: ``live.json`` in the output
directory, rewritten about once a second during tracking.

It holds each tracked frame's stamp, pose (the filter's estimate when the frame was added, in
the map's frame) and what the tracking knew of it so far: ``registered`` (a trusted map
registration entered the graph), ``bridging`` (odometry and IMU carry the pose) or ``lost``.
That is not the certification: the verdict comes after smoothing, and the final trajectory
is smoothed; the viewer says so. The file is written to a temporary name and renamed (a
reader never sees half a file), costs one pose read per frame and one small write per
interval, and changes nothing the run computes. It is removed when the run's outputs are
committed or aborted (``OutputWriter``): a finished output directory is as before.
"""

from __future__ import annotations

import json
import os
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

LIVE_FILE = "live.json"
FORMAT = "paloc-live/1"
EVERY_S = 1.0  # at most one write per interval (and one when tracking ends)
STATES = ("registered", "bridging", "lost")


def frame_state(trusted: bool, state: str) -> str:
    """The live state of a frame from its trust record (``quality.FrameTrust``)."""
    if trusted:
        return "registered"
    return "lost" if state == "lost" else "bridging"


class LiveTrajectory:
    """Collects the frames of the current tracking pass and writes them every ``every_s``.

    ``to_map`` maps engine poses (N, 4, 4) into the map's frame (``Inputs.to_map``)."""

    def __init__(
        self,
        out_dir: str | Path,
        to_map: Callable[[np.ndarray], np.ndarray] | None = None,
        every_s: float = EVERY_S,
        clock: Callable[[], float] = time.monotonic,
    ):
        self.path = Path(out_dir) / LIVE_FILE
        self.to_map = to_map
        self.every_s = every_s
        self.clock = clock
        self.passes = 0
        self.total: int | None = None
        self._reset()

    def _reset(self) -> None:
        self.stamps: list[float] = []
        self.poses: list[np.ndarray] = []
        self.last = -np.inf

    def begin(self, total: int | None = None) -> None:
        """A new tracking pass (a restart from another start replaces the frames so far)."""
        self.passes += 1
        self.total = total
        self._reset()

    def add(self, stamp: float, pose: np.ndarray, trust: list) -> None:
        """One tracked frame; ``trust`` is the pass's trust records so far (their states
        change when a gap closes, so they are read again at every write)."""
        self.stamps.append(float(stamp))
        self.poses.append(np.asarray(pose, dtype=np.float64))
        now = self.clock()
        if now - self.last >= self.every_s:
            self.write(trust)

    def write(self, trust: list, stage: str = "tracking") -> None:
        self.last = self.clock()
        write_live(self.path, self.document(trust, stage))

    def document(self, trust: list, stage: str = "tracking") -> dict[str, Any]:
        from paloc.core.geometry import matrix_to_quat

        n = len(self.stamps)
        poses = np.asarray(self.poses).reshape(n, 4, 4)
        if self.to_map is not None and n:
            poses = self.to_map(poses)
        xyzw = matrix_to_quat(poses[:, :3, :3]).reshape(n, 4) if n else np.zeros((0, 4))
        states = [frame_state(r.trusted, r.state) for r in trust[:n]]
        states += ["bridging"] * (n - len(states))
        return {
            "format": FORMAT,
            "pass": self.passes,
            "stage": stage,
            "frames": n,
            "frames_total": self.total,
            "t": [round(t, 6) for t in self.stamps],
            "xyz": np.round(poses[:, :3, 3], 4).tolist(),
            "wxyz": np.round(xyzw[:, [3, 0, 1, 2]], 5).tolist(),
            "state": states,
        }

    def remove(self) -> None:
        self.path.unlink(missing_ok=True)


def write_live(path: Path, document: dict[str, Any]) -> None:
    """Atomic: a temporary file in the same directory, renamed over ``path``."""
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    tmp.write_text(json.dumps(document, separators=(",", ":")))
    os.replace(tmp, path)


def read_live(path: str | Path) -> dict[str, Any] | None:
    """The live document at ``path``, or None when there is none (not yet, or no more)."""
    try:
        document = json.loads(Path(path).read_text())
    except (FileNotFoundError, json.JSONDecodeError):
        return None
    return document if isinstance(document, dict) and document.get("format") == FORMAT else None
