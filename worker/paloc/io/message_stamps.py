"""The stamp of a bag message, and nanoseconds as seconds without a second rounding.

Bags store times as integer nanoseconds; the engine works in float seconds. Every conversion
goes through here so that the same stamp read from a bag, a TUM file or a ``Scan`` compares
equal.
"""

from __future__ import annotations

from typing import Any


def seconds(ns: Any) -> Any:
    """int (or int64 array) nanoseconds -> float64 seconds, correctly rounded.

    ``ns * 1e-9`` rounds twice at epoch times (ns -> float has 256 ns steps); splitting off
    whole seconds gives the float nearest to the stamp, the same as parsing "%d.%09d" text
    (TUM files) and as ``Scan.stamp``, so that equal stamps compare equal.
    """
    return ns // 1_000_000_000 + (ns % 1_000_000_000) * 1e-9


def header_stamp_ns(msg: Any, fallback_ns: int) -> int:
    """The header stamp of a deserialized message in ns; ``fallback_ns`` if it has no header."""
    header = getattr(msg, "header", None)
    if header is None:
        return fallback_ns
    return int(header.stamp.sec) * 1_000_000_000 + int(header.stamp.nanosec)
