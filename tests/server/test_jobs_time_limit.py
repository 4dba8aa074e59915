"""The wall-time limit of a run attempt, from the settings and the sequence's duration."""

from __future__ import annotations

from paloc_server.core.config import Settings
from paloc_server.jobs.time_limit import run_time_limit


def test_limit_scales_with_the_sequence_and_names_how() -> None:
    limit = run_time_limit(Settings(), {"duration": 36.0})
    assert limit.seconds == 720
    assert limit.reason() == "run exceeded its 12 min time limit (20 × the 36 s sequence)"


def test_short_or_unknown_sequences_get_the_minimum() -> None:
    short = run_time_limit(Settings(), {"duration": 5.0})
    assert short.seconds == 600
    assert short.reason() == (
        "run exceeded its 10 min time limit (the minimum; 20 × the 5 s sequence is less)"
    )
    unknown = run_time_limit(Settings(), {})
    assert unknown.seconds == 600 and "duration is unknown" in unknown.reason()


def test_a_fixed_limit_wins() -> None:
    limit = run_time_limit(Settings(run_time_limit_seconds=90), {"duration": 3600.0})
    assert limit.seconds == 90
    assert limit.reason() == "run exceeded its 90 s time limit (PALOC_RUN_TIME_LIMIT_SECONDS)"
