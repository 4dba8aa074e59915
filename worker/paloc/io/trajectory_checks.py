"""A ``Trajectory`` from parsed poses, or an ``InputFileError`` that names the bad line.

Every trajectory reader (text files and bag topics) ends here, so every one refuses the same
things (zero quaternions, stamps that go back) with a message a user can act on.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from paloc.core.trajectory import Trajectory, TrajectoryError
from paloc.errors import InputFileError
from paloc.io.text_tables import NumberTable


def checked_trajectory(
    path: Path,
    t: np.ndarray,
    positions: np.ndarray,
    quats_xyzw: np.ndarray,
    table: NumberTable | None,
) -> Trajectory:
    """Construct, turning a validation failure into a file error that names the line.

    Repeated stamps are accepted and kept, as evo keeps them (``Trajectory.repeated_stamps``
    counts them for the report); a stamp earlier than the one before is refused: evo would
    fall back to pairing by brute force, and the file is out of order, which is a recording
    error to fix, not a convention.
    """

    def where(i: int) -> str:
        return f"line {table.line(i)}" if table is not None else f"pose {i}"

    norms = np.linalg.norm(quats_xyzw, axis=1)
    bad = norms < 1e-6
    if bad.any():
        raise InputFileError(path, f"{where(int(np.argmax(bad)))}: zero quaternion")
    if len(t) > 1:
        back = t[1:] < t[:-1]
        if back.any():
            i = int(np.argmax(back)) + 1
            raise InputFileError(
                path,
                f"{where(i)}: timestamp {t[i]:.9f} s is before the previous "
                f"{t[i - 1]:.9f} s (timestamps must not decrease; "
                f"{int(back.sum())} such steps)",
            )
    try:
        return Trajectory(t, positions, quats_xyzw, source=str(path))
    except TrajectoryError as exc:
        raise InputFileError(path, exc.problem) from exc
