"""The line a measurement table opens with: when, at which commit, on what machine, under
which load (before and after the measurement: the machine is shared, so say so)."""

from __future__ import annotations

import os
import subprocess
from datetime import UTC, datetime
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


class Provenance:
    """Started before a measurement (the load then), ``line()`` after it."""

    def __init__(self) -> None:
        self.started = datetime.now(UTC)
        self.load_before = os.getloadavg()[0]

    def line(self) -> str:
        load_after = os.getloadavg()[0]
        return (
            f"Measured {self.started:%Y-%m-%d %H:%M} UTC at {commit()}, {machine()}, load "
            f"{self.load_before:.1f} before / {load_after:.1f} after."
        )


def commit() -> str:
    """The short commit of this checkout, marked when the tree has local changes."""
    try:
        head = subprocess.run(
            ["git", "-C", str(ROOT), "rev-parse", "--short", "HEAD"],
            capture_output=True, text=True, check=True,
        ).stdout.strip()  # fmt: skip
        dirty = subprocess.run(
            ["git", "-C", str(ROOT), "status", "--porcelain", "--untracked-files=no"],
            capture_output=True, text=True, check=True,
        ).stdout.strip()  # fmt: skip
    except (OSError, subprocess.CalledProcessError):
        return "an unknown commit"
    return f"{head} (with local changes)" if dirty else head


def machine() -> str:
    """CPU model and core count (from /proc/cpuinfo), else the core count alone."""
    model = ""
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                model = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    cores = f"{os.cpu_count()} cores"
    return f"{model}, {cores}" if model else cores
