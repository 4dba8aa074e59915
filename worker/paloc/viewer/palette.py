"""The viewer's colours in one place, so the scene, the live GUI legend and docs/viewer.md
agree. RGB uint8."""

from __future__ import annotations

PRIOR_MAP = (110, 110, 110)  # grey: the reference the run is measured against
TRAJECTORY = (20, 110, 255)  # blue: the generated (ground-truth) trajectory
ODOMETRY = (255, 140, 0)  # orange: front-end odometry alone
MODE = {
    "full": (220, 30, 30),  # red: full 6-DoF map factor (the paper's red points)
    "partial": (255, 200, 0),  # amber: degenerate axes projected out
    "skipped": (200, 0, 200),  # magenta: no map factor at all
}
ELLIPSOID_OK = (235, 90, 90)  # light red: no axis flagged
ELLIPSOID_DEGENERATE = (150, 0, 0)  # dark red: at least one translation axis flagged
