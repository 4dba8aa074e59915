"""The stamps a user wants poses at: a file of stamps, a rate, or the messages of a topic.

A stamps file holds one stamp per line (more columns are allowed: the first is taken, so a TUM
or EuRoC file of another system gives its own stamps); integers of 16 digits or more are
nanoseconds (EuRoC, ROS), anything else seconds. Counts are bounded so no request asks for
unbounded memory.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from paloc.errors import ConfigError, InputFileError
from paloc.io.message_stamps import seconds

MAX_STAMPS = 20_000_000  # 200 Hz for 27 h
MAX_RATE_HZ = 2000.0
NS_DIGITS = 16  # 1e15 ns is 11.6 days after 1970, 1e15 s is no time anyone records


def stamps_at_rate(t0: float, t1: float, hz: float) -> np.ndarray:
    """Every 1/hz seconds from t0 to t1 (both included when they fall on the grid)."""
    if not 0.0 < hz <= MAX_RATE_HZ:
        raise ConfigError("rate", f"{hz} Hz is not in (0, {MAX_RATE_HZ:.0f}]")
    count = int(np.floor((t1 - t0) * hz + 1e-9)) + 1
    if count > MAX_STAMPS:
        raise ConfigError(
            "rate", f"{hz} Hz over {t1 - t0:.0f} s is {count} stamps (max {MAX_STAMPS})"
        )
    return t0 + np.arange(count) / hz


def stamps_from_text(text: str, source: str | Path) -> np.ndarray:
    """First column of each line that is not blank or a ``#`` comment (commas or spaces)."""
    values: list[float] = []
    for line_no, raw in enumerate(text.splitlines(), start=1):
        line = raw.strip()
        if not line or line.startswith("#") or (line_no == 1 and not line[0].isdigit()):
            continue  # a header row (EuRoC's starts with '#', a CSV's with a name)
        first = line.replace(",", " ").split()[0]
        nanoseconds = first.isdigit() and len(first) >= NS_DIGITS
        try:
            value = float(seconds(int(first))) if nanoseconds else float(first)
        except ValueError:
            raise InputFileError(source, f"line {line_no}: {first!r} is not a stamp") from None
        if not np.isfinite(value):
            raise InputFileError(source, f"line {line_no}: {first!r} is not a finite stamp")
        values.append(value)
        if len(values) > MAX_STAMPS:
            raise InputFileError(source, f"more than {MAX_STAMPS} stamps")
    if not values:
        raise InputFileError(source, "no stamps found")
    return np.asarray(values, dtype=np.float64)


def stamps_from_file(path: str | Path) -> np.ndarray:
    path = Path(path)
    if not path.is_file():
        raise InputFileError(path, "stamps file not found")
    if path.stat().st_size > 64 * MAX_STAMPS:
        raise InputFileError(path, f"{path.stat().st_size} bytes is too large for a stamps file")
    try:
        text = path.read_text()
    except (OSError, UnicodeDecodeError) as error:
        raise InputFileError(path, f"cannot read ({error})") from error
    return stamps_from_text(text, path)


def stamps_of_topic(bag: str | Path, topic: str) -> np.ndarray:
    """Header stamps of every message of ``topic`` in a bag (read from the bytes: a camera
    topic is not decoded)."""
    from paloc.io.bag_reader import SequenceReader

    with SequenceReader(bag, require_lidar=False) as reader:
        if topic not in {t.name for t in reader.topics}:
            names = ", ".join(sorted(t.name for t in reader.topics))
            raise InputFileError(bag, f"no topic {topic!r} (topics: {names})")
        stamps = reader.header_stamps(topic)
    if len(stamps) == 0:
        raise InputFileError(bag, f"topic {topic!r} has no messages")
    return np.sort(seconds(stamps).astype(np.float64))
