"""The scans of one pass over the bag, each with its front-end step.

Every pass (the start, a deferred start's tracking, the tracking) reads the bag the same way:
scans with too few valid points are skipped with a warning and a diagnostics row, the cancel
check is polled before each scan and progress is reported after it.
"""

from __future__ import annotations

import logging
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

from paloc.engine.inputs import Inputs
from paloc.errors import PalocError
from paloc.io.types import Scan

if TYPE_CHECKING:
    from paloc.engine.diagnostics import Row
    from paloc.engine.odometry import Odometry, OdometryStep

log = logging.getLogger(__name__)


class RunCancelledError(PalocError):
    """The caller's cancel check returned True."""


@dataclass
class Frame:
    """A usable scan of the pass and the front end's step on it."""

    scan: Scan
    step: OdometryStep  # body pose in the odometry frame, deskewed points
    valid: int  # points within the range limits
    started: float  # perf_counter at the start of the frame (per-frame timing)
    ms_odometry: float


@dataclass
class FrameSource:
    """Iterates the usable frames of one pass with a fresh front end.

    ``diag`` collects the pass's diagnostics rows in bag order: one per skipped scan here,
    one per frame from whoever processes the frames; ``warnings`` the skipped scans'
    messages.
    """

    inputs: Inputs
    progress: Callable[[int, int], None] | None = None
    cancel: Callable[[], bool] | None = None
    odometry: Odometry | None = None
    done: int = 0
    diag: list[Row] = field(default_factory=list)
    warnings: list[str] = field(default_factory=list)

    def __post_init__(self) -> None:
        if self.odometry is None:
            self.odometry = self.inputs.odometry()

    def __iter__(self) -> Iterator[Frame]:
        inp, cfg = self.inputs, self.inputs.cfg.input
        assert self.odometry is not None  # set by __post_init__
        for scan, valid, make_step in self.odometry.frames(inp.reader, inp.start, inp.stop):
            self.done += 1
            if self.cancel is not None and self.cancel():
                raise RunCancelledError(f"cancelled after {self.done - 1} of {inp.total} frames")
            started = time.perf_counter()
            if valid < cfg.min_points or make_step is None:
                msg = (
                    f"scan at {scan.stamp:.3f} s has {valid} valid points "
                    f"(< {cfg.min_points}); skipped"
                )
                log.warning(msg)
                self.warnings.append(msg)
                self.diag.append(
                    {"frame": -1, "t": scan.stamp, "points": valid, "map_mode": "scan_skipped"}
                )
                self.report()
                continue
            step = make_step()
            yield Frame(scan, step, valid, started, (time.perf_counter() - started) * 1e3)
            self.report()

    def report(self) -> None:
        if self.progress:
            self.progress(self.done, self.inputs.total)
