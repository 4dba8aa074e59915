"""The stamp of a bag message, and nanoseconds as seconds without a second rounding.

Bags store times as integer nanoseconds; the engine works in float seconds. Every conversion
goes through here so that the same stamp read from a bag, a TUM file or a ``Scan`` compares
equal.
"""

from __future__ import annotations

import struct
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


def raw_header_stamp_ns(raw: Any, fallback_ns: int) -> int:
    """The header stamp in ns of a serialized message, without deserializing it: sec/nanosec
    are bytes 4..12 in ROS1 (after seq) and in CDR (after the encapsulation header) for every
    message that starts with a Header; ``fallback_ns`` for a message shorter than that."""
    head = bytes(raw[:12])
    if len(head) < 12:
        return fallback_ns
    sec, nsec = struct.unpack_from("<II", head, 4)
    return sec * 1_000_000_000 + nsec
