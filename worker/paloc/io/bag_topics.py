"""The topics of a bag: counts and rates from its index, and the choice of the LiDAR and IMU
topics (the one with the most messages, preferring raw sensor topics, unless overridden).
"""

from __future__ import annotations

import logging
from pathlib import Path
from typing import Any

from paloc.errors import ConfigError, InputFileError
from paloc.io.types import TopicInfo

log = logging.getLogger("paloc.io.bag_reader")  # logged as the reader's messages

# words in topic names of clouds that are outputs of some processing, not the raw sensor
PROCESSED = ("deskew", "registered", "map", "filtered", "downsampl", "local", "global", "undist")


def topic_infos(reader: Any, is_ros1: bool) -> list[TopicInfo]:
    """Topics with counts from the index; rates only where the index has every time."""
    by_topic: dict[str, list[Any]] = {}
    for conn in reader.connections:
        by_topic.setdefault(conn.topic, []).append(conn)
    out = []
    for topic, conns in sorted(by_topic.items()):
        count = sum(c.msgcount for c in conns)
        rate = None
        if is_ros1 and count > 1:  # a ROS1 index has every message's time
            times = [e.time for c in conns for e in c.owner.indexes.get(c.id, ())]
            span = (max(times) - min(times)) * 1e-9
            rate = (count - 1) / span if span > 0 else None
        extra = {"rate_from": "index" if rate else None, "connections": len(conns)}
        out.append(TopicInfo(topic, conns[0].msgtype, count, rate, extra))
    return out


def choose_topic(
    path: Path,
    topics: list[TopicInfo],
    override: str | None,
    msgtypes: tuple[str, ...],
    option: str,
    required: bool,
) -> str | None:
    """The topic of one of ``msgtypes`` to read: ``override`` when given (checked), else the
    best candidate; None (or an ``InputFileError`` when ``required``) without any."""
    candidates = [t for t in topics if t.msgtype in msgtypes]
    listing = ", ".join(f"{t.name} ({t.msgtype})" for t in topics) or "none"
    wanted = " or ".join(msgtypes)
    if override is not None:
        match = next((t for t in topics if t.name == override), None)
        if match is None:
            raise ConfigError(option, f"topic {override!r} is not in {path}; topics: {listing}")
        if match.msgtype not in msgtypes:
            raise ConfigError(
                option, f"topic {override!r} has type {match.msgtype}, expected {wanted}"
            )
        return override
    if not candidates:
        if required:
            nor = " (nor a Livox CustomMsg)" if len(msgtypes) > 1 else ""
            raise InputFileError(path, f"no {msgtypes[0]} topic{nor}; topics: {listing}")
        return None

    def score(t: TopicInfo) -> tuple:
        raw = not any(w in t.name.lower() for w in PROCESSED)
        return (raw, t.count, t.name)

    best = max(candidates, key=score)
    if len(candidates) > 1:
        log.info(
            "%s: several %s topics (%s); using %s (override with --%s)",
            path,
            wanted,
            ", ".join(t.name for t in candidates),
            best.name,
            option.replace("_", "-"),
        )
    return best.name
