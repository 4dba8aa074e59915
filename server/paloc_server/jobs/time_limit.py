"""The wall-time limit of a run attempt.

``PALOC_RUN_TIME_LIMIT_SECONDS`` if set; otherwise ``max(PALOC_RUN_TIME_LIMIT_MIN_SECONDS,
PALOC_RUN_TIME_LIMIT_FACTOR x the sequence's duration)``: by default max(10 min, 20 x the
recording), far beyond what a healthy run takes (a few times real time on two cores) and short
of a run that hangs for ever. An attempt over its limit is killed and the run fails, without
retry, with the limit in the reason.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from paloc_server.core.config import Settings


def format_seconds(value: float) -> str:
    if value >= 120:
        return f"{value / 60:.3g} min"
    return f"{value:.3g} s"


@dataclass(frozen=True)
class TimeLimit:
    seconds: float
    why: str  # how it was derived, e.g. "20 × the 36 s sequence"

    def reason(self) -> str:
        return f"run exceeded its {format_seconds(self.seconds)} time limit ({self.why})"


def run_time_limit(settings: Settings, sequence_info: dict[str, Any] | None) -> TimeLimit:
    if settings.run_time_limit_seconds is not None:
        return TimeLimit(settings.run_time_limit_seconds, "PALOC_RUN_TIME_LIMIT_SECONDS")
    floor = settings.run_time_limit_min_seconds
    factor = settings.run_time_limit_factor
    duration = (sequence_info or {}).get("duration")
    try:
        duration = float(duration) if duration is not None else None
    except (TypeError, ValueError):
        duration = None
    if duration is None or duration <= 0:
        return TimeLimit(floor, "the sequence's duration is unknown")
    scaled = factor * duration
    sequence = f"the {format_seconds(duration)} sequence"
    if scaled <= floor:
        return TimeLimit(floor, f"the minimum; {factor:g} × {sequence} is less")
    return TimeLimit(scaled, f"{factor:g} × {sequence}")
