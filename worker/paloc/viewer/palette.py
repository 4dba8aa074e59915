"""The viewer's colours in one place, so the scene, the live GUI legend and docs/viewer.md
agree. RGB uint8. The trajectory is coloured by map-factor mode; the assembled map uses jet
(error_colors.py), so the trajectory colours avoid green/cyan."""

from __future__ import annotations

import numpy as np

PRIOR_MAP = (110, 110, 110)  # grey: the reference the run is measured against
ODOMETRY = (150, 70, 220)  # violet: front-end odometry alone
MODE = {
    "full": (20, 110, 255),  # blue: full 6-DoF map factor (also frames without diagnostics)
    "partial": (255, 190, 0),  # amber: degenerate directions projected out
    "skipped": (230, 0, 40),  # red: no map factor at all
}
TRAJECTORY = MODE["full"]
ELLIPSOID_OK = (240, 150, 150)  # pink: no axis flagged
ELLIPSOID_DEGENERATE = (150, 0, 0)  # dark red: at least one translation axis flagged


def mode_colors(modes: np.ndarray) -> np.ndarray:
    """(N,) map-factor modes -> (N, 3) uint8: partial amber; skipped, and disabled (a run
    without the map factor), red; anything else blue."""
    out = np.tile(np.array(TRAJECTORY, np.uint8), (len(modes), 1))
    out[modes == "partial"] = MODE["partial"]
    out[(modes == "skipped") | (modes == "disabled")] = MODE["skipped"]
    return out
