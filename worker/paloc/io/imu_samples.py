"""A topic's IMU samples as the engine reads them: checked for gaps and jumps
(``stream_health``), in stamp order, one sample per instant (the first recorded), and the
acceleration in m/s^2 (``imu_units``).
"""

from __future__ import annotations

import logging
from pathlib import Path

import numpy as np

from paloc.io.imu_units import AccUnit, detect_acc_unit
from paloc.io.message_stamps import seconds
from paloc.io.stream_health import StreamHealth, stream_health
from paloc.io.types import ImuData

log = logging.getLogger("paloc.io.bag_reader")  # logged as the reader's messages


def tidy_imu(
    path: Path,
    topic: str,
    t: np.ndarray,
    acc: np.ndarray,
    gyr: np.ndarray,
    acc_unit_option: str,
) -> tuple[ImuData, StreamHealth, AccUnit]:
    """The samples (int64 ns stamps, record order) as ``ImuData``, their health and the
    acceleration unit found; problems are logged."""
    n = len(t)
    health = stream_health(t)
    if not health.clean:
        log.warning("%s: %s: %s", path, topic, health.label)
    if n > 1 and np.any(np.diff(t) < 0):
        log.warning("%s: %s stamps are not monotonic; sorting them", path, topic)
        order = np.argsort(t, kind="stable")
        t, acc, gyr = t[order], acc[order], gyr[order]
    if n > 1 and np.any(np.diff(t) == 0):  # one sample per instant (the first recorded)
        unique = np.concatenate([[True], np.diff(t) != 0])
        t, acc, gyr = t[unique], acc[unique], gyr[unique]
    unit = detect_acc_unit(acc, gyr, acc_unit_option)
    if unit.unit == "g":
        log.warning("%s: %s acceleration is in %s", path, topic, unit.label)
        acc = acc * unit.scale
    elif unit.unit == "unknown":
        log.warning("%s: %s acceleration unit %s", path, topic, unit.label)
    return ImuData(seconds(t), acc, gyr), health, unit
