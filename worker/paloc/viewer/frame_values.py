"""Per-frame values the trajectory can be coloured by, and how each maps to colours.

"certification" (the quality verdict) is the default, because it says which stretches are
ground truth; "map factor" is the fallback for runs whose engine wrote no per-frame status.
The scalars use the turbo ramp over their 2nd-98th percentile, so one outlier frame does not
wash out the rest.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from paloc.viewer import palette
from paloc.viewer.run_outputs import RunOutputs

CERTIFICATION, MAP_FACTOR = "certification", "map factor"
SLAM_ERROR = "SLAM error"  # only with a scored SLAM trajectory (slam_overlay.py)
SCALARS = ("map fitness", "D_e", "covariance trace", "speed")
COLOURINGS = (CERTIFICATION, MAP_FACTOR, *SCALARS)


@dataclass
class Colouring:
    name: str
    colors: np.ndarray  # (N, 3) uint8 per pose
    low: float = np.nan  # scalar range shown by the colour bar
    high: float = np.nan
    unit: str = ""


def speed(run: RunOutputs) -> np.ndarray:
    """m/s between consecutive poses; pose 0 takes the first step's speed."""
    p, t = run.trajectory.positions, run.trajectory.timestamps
    dt = np.maximum(np.diff(t), 1e-6)
    v = np.linalg.norm(np.diff(p, axis=0), axis=1) / dt
    return np.concatenate([v[:1], v])


def covariance_trace(run: RunOutputs) -> np.ndarray:
    """Trace of the position block of each pose's marginal covariance (m²); NaN without it."""
    if run.covariance is None:
        return np.full(len(run), np.nan)
    return np.trace(run.covariance[:, 3:, 3:], axis1=1, axis2=2)


def scalar(run: RunOutputs, name: str) -> tuple[np.ndarray, str]:
    """(values per pose, unit) of one of ``SCALARS``."""
    if name == "map fitness":
        return run.diagnostics.fitness, ""
    if name == "D_e":
        return run.diagnostics.d_e, ""
    if name == "covariance trace":
        return covariance_trace(run), "m²"
    if name == "speed":
        return speed(run), "m/s"
    raise ValueError(f"unknown per-frame value {name!r}; one of {', '.join(SCALARS)}")


def default_colouring(run: RunOutputs) -> str:
    return CERTIFICATION if run.diagnostics.has_status else MAP_FACTOR


def robust_range(values: np.ndarray) -> tuple[float, float]:
    finite = values[np.isfinite(values)]
    if not len(finite):
        return 0.0, 1.0
    lo, hi = (float(v) for v in np.percentile(finite, [2, 98]))
    return lo, hi if hi > lo else lo + max(abs(lo) * 1e-3, 1e-9)


def colouring(run: RunOutputs, name: str) -> Colouring:
    """The colours of every pose under colouring ``name`` (one of ``COLOURINGS``)."""
    if name == CERTIFICATION:
        return Colouring(name, palette.status_colors(run.diagnostics.status))
    if name == MAP_FACTOR:
        return Colouring(name, palette.mode_colors(run.diagnostics.mode))
    values, unit = scalar(run, name)
    lo, hi = robust_range(values)
    return Colouring(name, palette.turbo((values - lo) / (hi - lo)), lo, hi, unit)


def format_value(value: float, unit: str) -> str:
    if not np.isfinite(value):
        return "–"
    text = f"{value:.3g}" if abs(value) < 1e4 else f"{value:.3e}"
    return f"{text} {unit}".strip()
