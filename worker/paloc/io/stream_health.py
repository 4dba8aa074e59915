"""Gaps, clock jumps and repeated stamps in a stream of header stamps, so that a bag with
dropped messages or a clock that jumped is reported before a run, not discovered in it.

The nominal period is the median interval. An interval above 1.5 periods (and up to
``JUMP`` s) is a gap of round(dt / period) - 1 dropped messages; a longer one is a forward
clock jump, a negative one a backward jump (a clock reset, or stamps from two sources),
a zero one a repeated stamp.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field

import numpy as np

JUMP = 1.0  # s: a forward step longer than this (and than 20 periods) is a clock jump


@dataclass
class StreamHealth:
    messages: int
    period: float | None  # s, median interval
    dropped: int = 0  # messages missing in gaps
    gaps: int = 0
    longest_gap: float = 0.0  # s
    jumps_forward: int = 0
    jumps_backward: int = 0
    repeated: int = 0
    jump_at: list[float] = field(default_factory=list)  # s from the first stamp, first 5

    def to_dict(self) -> dict:
        return asdict(self)

    @property
    def clean(self) -> bool:
        return not (self.dropped or self.jumps_forward or self.jumps_backward or self.repeated)

    @property
    def label(self) -> str:
        if self.period is None:
            return f"{self.messages} messages"
        parts = [f"{self.messages} messages every {self.period * 1e3:.1f} ms"]
        if self.dropped:
            parts.append(
                f"{self.dropped} dropped in {self.gaps} gaps (longest {self.longest_gap:.3f} s)"
            )
        jumps = self.jumps_forward + self.jumps_backward
        if jumps:
            at = ", ".join(f"{t:.2f}" for t in self.jump_at)
            parts.append(
                f"{jumps} clock jumps ({self.jumps_forward} forward, "
                f"{self.jumps_backward} backward; at {at} s)"
            )
        if self.repeated:
            parts.append(f"{self.repeated} repeated stamps")
        return ", ".join(parts)


def stream_health(stamps_ns: np.ndarray) -> StreamHealth:
    """Health of int64 nanosecond stamps in arrival (record) order."""
    t = np.asarray(stamps_ns, dtype=np.int64)
    if t.size < 3:
        return StreamHealth(int(t.size), None)
    dt = np.diff(t) * 1e-9
    positive = dt[dt > 0]
    if positive.size == 0:
        return StreamHealth(int(t.size), None, repeated=int(dt.size))
    # a single stamp out of line (back, then on from where it was): the step after it is
    # measured from the stamp before it, not counted as a gap
    for i in np.flatnonzero(dt[:-1] < 0):
        if t[i + 2] > t[i]:
            dt[i + 1] = (t[i + 2] - t[i]) * 1e-9
    period = float(np.median(positive))
    jump = max(JUMP, 20 * period)
    forward = dt > jump
    backward = dt < 0
    gap = (dt > 1.5 * period) & ~forward
    missing = np.rint(dt[gap] / period).astype(np.int64) - 1
    jump_idx = np.flatnonzero(forward | backward)[:5]
    return StreamHealth(
        messages=int(t.size),
        period=period,
        dropped=int(missing.sum()),
        gaps=int(gap.sum()),
        longest_gap=float(dt[gap].max()) if gap.any() else 0.0,
        jumps_forward=int(forward.sum()),
        jumps_backward=int(backward.sum()),
        repeated=int((dt == 0).sum()),
        jump_at=[round(float((t[i + 1] - t[0]) * 1e-9), 3) for i in jump_idx],
    )
