"""Numbers from whitespace or comma separated text files, strictly, naming the bad line.

Trajectory files (TUM, KITTI and its times file, EuRoC CSV) are tables of numbers. A wrong
column count or a non-number must be an error that names the file and the line, never a
silently skipped line; and a well-formed file of 100 k poses must still parse at numpy's C
speed. ``read_table`` does both: the fast reader first, the line-by-line one to find the
problem.
"""

from __future__ import annotations

import io
import warnings
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from paloc.errors import InputFileError


@dataclass
class NumberTable:
    """Parsed numbers of a text file, with the text kept to name a row's line on demand."""

    values: np.ndarray  # (N, C) float64
    text: str

    def line(self, row: int) -> int:
        """1-based line number of data row ``row``; only error messages need it."""
        n = -1
        for number, raw in enumerate(self.text.splitlines(), start=1):
            line = raw.strip()
            if line and not line.startswith("#"):
                n += 1
                if n == row:
                    return number
        raise IndexError(row)


def read_table(
    path: Path, columns: int | tuple[int, ...], what: str, min_columns: int | None = None
) -> NumberTable:
    """Numbers from a whitespace/comma separated file.

    ``columns`` is the accepted column count(s); with ``min_columns`` any count >= it is
    accepted and only the first ``min_columns`` values are kept (EuRoC has extra state columns).
    A well-formed file is parsed by numpy's C reader; anything it does not take goes through
    the line-by-line parser, which finds and names the offending line.
    """
    try:
        text = path.read_text()
    except (OSError, UnicodeDecodeError) as exc:
        raise InputFileError(path, f"cannot read: {exc}") from exc
    accepted = (columns,) if isinstance(columns, int) else columns
    keep = min_columns or max(accepted)
    values = _parse_fast(text, accepted, min_columns)
    if values is None:
        values = _parse_strict(path, text, accepted, min_columns, what)
    return NumberTable(values[:, :keep], text)


def _parse_fast(text: str, accepted: tuple[int, ...], min_columns: int | None) -> np.ndarray | None:
    """The whole table at C speed, or None if anything is unusual (the strict parser then runs)."""
    if "#" in text and not _comments_are_whole_lines(text):
        return None
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("error")  # numpy only warns on a file without data
            data = np.loadtxt(
                io.StringIO(text.replace(",", " ") if "," in text else text),
                dtype=np.float64,
                comments="#",
                ndmin=2,
            )
    except (ValueError, UserWarning):
        return None
    n = data.shape[1]
    if (min_columns is not None and n < min_columns) or (min_columns is None and n not in accepted):
        return None
    return data if np.isfinite(data).all() else None


def _comments_are_whole_lines(text: str) -> bool:
    """True when every ``#`` starts a line (after blanks): the only comments the format has."""
    i = text.find("#")
    while i >= 0:
        start = text.rfind("\n", 0, i) + 1
        if text[start:i].strip():
            return False
        end = text.find("\n", i)
        if end < 0:
            return True
        i = text.find("#", end)
    return True


def _parse_strict(
    path: Path, text: str, accepted: tuple[int, ...], min_columns: int | None, what: str
) -> np.ndarray:
    """Line by line; raises on the first bad line, naming it (blank and # lines skipped)."""
    rows: list[list[float]] = []
    keep = min_columns or max(accepted)
    for number, raw in enumerate(text.splitlines(), start=1):
        line = raw.strip()
        if not line or line.startswith("#"):
            continue
        parts = line.replace(",", " ").split()
        n = len(parts)
        if (min_columns is not None and n < min_columns) or (
            min_columns is None and n not in accepted
        ):
            expected = f"at least {min_columns}" if min_columns else " or ".join(map(str, accepted))
            raise InputFileError(path, f"line {number}: {n} values, expected {expected} for {what}")
        try:
            values = [float(p) for p in parts[:keep]]
        except ValueError:
            bad = next(p for p in parts[:keep] if not _is_float(p))
            raise InputFileError(path, f"line {number}: {bad!r} is not a number ({what})") from None
        if not all(np.isfinite(values)):
            raise InputFileError(path, f"line {number}: non-finite value (NaN or inf)")
        rows.append(values)
    if not rows:
        raise InputFileError(path, f"no poses found (expected {what})")
    return np.asarray(rows, dtype=np.float64)


def _is_float(text: str) -> bool:
    try:
        float(text)
    except ValueError:
        return False
    return True
