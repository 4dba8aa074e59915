"""A run's quality verdict on the command line: one line and an exit code, the same for
``paloc run`` (from ``run.json``) and ``paloc submit --wait`` (from the service), so a script
can tell certified ground truth from a degraded or failed one without reading JSON."""

from __future__ import annotations

from typing import Any

from paloc.errors import ConfigError

# exit codes of a run that wrote its trajectory but cannot certify all of it
EXIT_DEGRADED = 3
EXIT_FAIL = 4
SEGMENTS_SHOWN = 5  # uncertified stretches listed by ``segment_lines``


def verdict_line(quality: dict[str, Any] | None, ended_early: str | None = None) -> str:
    """``quality PASS: 100.0 % of frames certified, longest uncertified gap 0.0 s``."""
    if not quality:
        return "quality UNKNOWN: the engine reported no quality verdict"
    line = (
        f"quality {quality.get('verdict', 'fail').upper()}: "
        f"{quality.get('certified_coverage', 0) * 100:.1f} % of frames certified, "
        f"longest uncertified gap {quality.get('longest_gap_s', 0):.1f} s"
    )
    if ended_early:
        line += f"; the run ended early: {ended_early}"
    return line


def segment_lines(quality: dict[str, Any] | None) -> list[str]:
    """Why the verdict is not pass, and the first uncertified stretches, one line each."""
    if not quality:
        return []
    ended_early = quality.get("ended_early")  # already on the verdict line
    lines = [f"  {reason}" for reason in quality.get("reasons", []) if reason != ended_early]
    segments = quality.get("segments", [])
    for seg in segments[:SEGMENTS_SHOWN]:
        first, last = seg["frames"]
        lines.append(
            f"  {seg['status']}: frames {first}-{last} ({seg['seconds']:.1f} s): {seg['reason']}"
        )
    if len(segments) > SEGMENTS_SHOWN:
        lines.append(f"  ... and {len(segments) - SEGMENTS_SHOWN} more uncertified stretches")
    return lines


def verdict_exit(
    quality: dict[str, Any] | None,
    allow_degraded: bool = False,
    min_coverage: float | None = None,
) -> tuple[int, str | None]:
    """(exit code, why it is not 0): 0 pass, 3 degraded (0 with ``allow_degraded``), 4 fail
    or no verdict; 4 whenever the certified coverage is below ``min_coverage``."""
    verdict = (quality or {}).get("verdict")
    coverage = (quality or {}).get("certified_coverage")
    if min_coverage is not None and (coverage is None or coverage < min_coverage):
        shown = "unknown" if coverage is None else f"{coverage * 100:.1f} %"
        return EXIT_FAIL, f"certified coverage {shown} is below --min-coverage {min_coverage:g}"
    if verdict == "pass":
        return 0, None
    if verdict == "degraded":
        return (0, None) if allow_degraded else (EXIT_DEGRADED, "the ground truth is degraded")
    if verdict == "fail":
        return EXIT_FAIL, "the ground truth fails its quality thresholds"
    return EXIT_FAIL, "the run has no quality verdict"


def check_min_coverage(value: float | None) -> float | None:
    """``--min-coverage`` is a fraction of frames (0.99 for 99 %)."""
    if value is not None and not 0.0 <= value <= 1.0:
        raise ConfigError(
            "--min-coverage", f"must be a fraction from 0 to 1 (0.99 for 99 %), not {value:g}"
        )
    return value
