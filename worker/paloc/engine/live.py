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
from typing import TYPE_CHECKING, Any

import numpy as np

from paloc.core.arrays import FloatArray

if TYPE_CHECKING:
    from paloc.engine.quality import FrameTrust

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

    ``to_map`` maps engine poses (N, 4, 4) into the map's frame (``Inputs.to_map``). Each
    frame is turned into its JSON text once, when it is added, so a write only joins text
    and the states: about 7 ms for 10 000 frames (0.5 MB)."""

    def __init__(
        self,
        out_dir: str | Path,
        to_map: Callable[[FloatArray], FloatArray] | None = None,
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
        self._t: list[str] = []
        self._xyz: list[str] = []
        self._wxyz: list[str] = []
        self._q: FloatArray | None = None  # the last quaternion, for sign continuity
        self.last = -np.inf

    @property
    def frames(self) -> int:
        return len(self._t)

    def begin(self, total: int | None = None) -> None:
        """A new tracking pass (a restart from another start replaces the frames so far)."""
        self.passes += 1
        self.total = total
        self._reset()

    def add(self, stamp: float, pose: FloatArray, trust: list[FrameTrust]) -> None:
        """One tracked frame; ``trust`` is the pass's trust records so far (their states
        change when a gap closes, so they are read again at every write)."""
        from scipy.spatial.transform import Rotation

        T = np.asarray(pose, dtype=np.float64)
        if self.to_map is not None:
            T = self.to_map(T[None])[0]
        x, y, z, w = Rotation.from_matrix(T[:3, :3]).as_quat()
        q = np.array([w, x, y, z])
        if (self._q is None and w < 0) or (self._q is not None and q @ self._q < 0):
            q = -q  # the same rotation, no sign flip between neighbours
        self._q = q
        self._t.append(_number(stamp, 6))
        self._xyz.append("[" + ",".join(_number(v, 4) for v in T[:3, 3]) + "]")
        self._wxyz.append("[" + ",".join(_number(v, 5) for v in q) + "]")
        if self.clock() - self.last >= self.every_s:
            self.write(trust)

    def write(self, trust: list[FrameTrust], stage: str = "tracking") -> None:
        self.last = self.clock()
        write_live(self.path, self.text(trust, stage))

    def text(self, trust: list[FrameTrust], stage: str = "tracking") -> str:
        """The document as JSON text (``document`` parsed)."""
        n = self.frames
        states = [frame_state(r.trusted, r.state) for r in trust[:n]]
        states += ["bridging"] * (n - len(states))
        head = {
            "format": FORMAT,
            "pass": self.passes,
            "stage": stage,
            "frames": n,
            "frames_total": self.total,
        }
        return (
            json.dumps(head, separators=(",", ":"))[:-1]
            + ',"t":['
            + ",".join(self._t)
            + '],"xyz":['
            + ",".join(self._xyz)
            + '],"wxyz":['
            + ",".join(self._wxyz)
            + '],"state":'
            + json.dumps(states, separators=(",", ":"))
            + "}"
        )

    def document(self, trust: list[FrameTrust], stage: str = "tracking") -> dict[str, Any]:
        parsed: dict[str, Any] = json.loads(self.text(trust, stage))
        return parsed

    def remove(self) -> None:
        self.path.unlink(missing_ok=True)


def _number(value: float, digits: int) -> str:
    """``value`` rounded, as JSON (finite: the poses and stamps of tracked frames)."""
    return repr(round(float(value), digits) + 0.0)


def write_live(path: Path, text: str) -> None:
    """Atomic: a temporary file in the same directory, renamed over ``path``."""
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    tmp.write_text(text)
    os.replace(tmp, path)


def read_live_text(path: str | Path) -> str | None:
    """The live document's JSON text at ``path`` as written (a server passes it on without
    parsing it), or None when there is none (not yet, or no more)."""
    try:
        text = Path(path).read_text()
    except FileNotFoundError:
        return None
    return text if text.startswith(f'{{"format":"{FORMAT}"') and text.endswith("}") else None


def read_live(path: str | Path) -> dict[str, Any] | None:
    """The live document at ``path``, or None when there is none (not yet, or no more)."""
    text = read_live_text(path)
    try:
        document = json.loads(text) if text is not None else None
    except json.JSONDecodeError:
        return None
    return document if isinstance(document, dict) and document.get("format") == FORMAT else None


TAIL_OVERLAP = 100  # frames sent again: the states of the last frames may still change


def live_tail(text: str, after: int, passes: int) -> str:
    """The live document from frame ``after`` on (less ``TAIL_OVERLAP``), for a viewer that has
    drawn ``after`` frames of pass ``passes``: a 30-min run's document is ~0.7 MB, polled each
    second. ``from`` says where the arrays start; another pass (smoothing rewrites every pose)
    or a shorter document gives the whole document (``from`` 0)."""
    doc = json.loads(text)
    start = max(0, after - TAIL_OVERLAP)
    if doc.get("pass") != passes or after > doc.get("frames", 0):
        start = 0
    for key in ("t", "xyz", "wxyz", "state"):
        if isinstance(doc.get(key), list):
            doc[key] = doc[key][start:]
    doc["from"] = start
    return json.dumps(doc, separators=(",", ":"))
