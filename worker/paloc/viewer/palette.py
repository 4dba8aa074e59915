"""The viewer's colours in one place, so the scene, the legend and docs/viewer.md agree.

RGB uint8. Three families that never share a hue, so a glance tells which is which:

- the trajectory's certification (green / amber / red, the same as the web UI's timeline),
- per-frame scalars and errors on ``turbo`` (blue = low, red = high), on the trajectory and
  on error-coloured maps,
- the prior map by height on a desaturated blue-to-ivory ramp: brightness reads as height and
  the map stays in the background of the coloured trajectory.
"""

from __future__ import annotations

import numpy as np

BACKGROUND = (27, 31, 39)  # dark slate, as RViz and Foxglove: colours stand out on it
PRIOR_MAP = (110, 110, 110)  # grey: a map with no height (flat)
ODOMETRY = (186, 120, 255)  # violet: front-end odometry alone
MODE = {
    "full": (20, 110, 255),  # blue: full 6-DoF map factor (also frames without diagnostics)
    "partial": (255, 190, 0),  # amber: degenerate directions projected out
    "skipped": (230, 0, 40),  # red: no map factor at all
}
STATUS = {  # the quality verdict per frame; web/js/views.js STATUS_COLORS has the same
    "certified": (63, 181, 107),
    "bridged": (240, 162, 2),
    "lost": (214, 69, 69),
}
NO_STATUS = (150, 156, 168)  # a frame the verdict does not cover
WEAK_DIRECTION = (255, 64, 200)  # magenta arrows along a degenerate frame's weak axis
CURRENT_SCAN = (80, 220, 255)  # cyan: the run's own scan of the frame shown, on the map
TRAJECTORY = MODE["full"]
ELLIPSOID_OK = (240, 150, 150)  # pink: no axis flagged
ELLIPSOID_DEGENERATE = (150, 0, 0)  # dark red: at least one translation axis flagged
AXES = ((230, 60, 60), (70, 200, 90), (70, 130, 255))  # x, y, z
GRID_SECTION = (84, 92, 108)
GRID_DOT = (74, 82, 98)  # the 1 m crossings: a dot shows less than a line, so lighter

# height ramp: (position in [0, 1], RGB)
HEIGHT_STOPS = ((0.0, (46, 64, 110)), (0.45, (92, 128, 170)), (1.0, (236, 230, 214)))


def mode_colors(modes: np.ndarray) -> np.ndarray:
    """(N,) map-factor modes -> (N, 3) uint8: partial amber; skipped, and disabled (a run
    without the map factor), red; anything else blue."""
    out = np.tile(np.array(TRAJECTORY, np.uint8), (len(modes), 1))
    out[modes == "partial"] = MODE["partial"]
    out[(modes == "skipped") | (modes == "disabled")] = MODE["skipped"]
    return out


def status_colors(status: np.ndarray) -> np.ndarray:
    """(N,) certified / bridged / lost -> (N, 3) uint8; anything else grey."""
    out = np.tile(np.array(NO_STATUS, np.uint8), (len(status), 1))
    for name, rgb in STATUS.items():
        out[status == name] = rgb
    return out


def to_hex(rgb: tuple[int, int, int]) -> str:
    return "#{:02x}{:02x}{:02x}".format(*rgb)


def ramp(values: np.ndarray, stops=HEIGHT_STOPS) -> np.ndarray:
    """(N,) in [0, 1] -> (N, 3) uint8, linear between ``stops``."""
    v = np.clip(np.nan_to_num(np.asarray(values, float), nan=0.0), 0.0, 1.0)
    xs = [s[0] for s in stops]
    return (
        np.column_stack([np.interp(v, xs, [s[1][c] for s in stops]) for c in range(3)])
        .round()
        .astype(np.uint8)
    )


def height_range(z: np.ndarray) -> tuple[float, float]:
    """The 2nd to 98th percentile of ``z``: a few stray points do not flatten the ramp."""
    if len(z) == 0:
        return 0.0, 1.0
    lo, hi = (float(v) for v in np.percentile(z, [2, 98]))
    return lo, max(hi, lo + 1e-3)


def height_colors(z: np.ndarray, lo: float, hi: float) -> np.ndarray:
    return ramp((np.asarray(z, float) - lo) / (hi - lo))


def turbo(values: np.ndarray) -> np.ndarray:
    """(N,) in [0, 1] -> (N, 3) uint8 on matplotlib's turbo (NaN: grey), without its darkest
    ends, which vanish on the dark background."""
    from matplotlib import colormaps

    v = np.asarray(values, float)
    rgb = colormaps["turbo"](0.08 + 0.86 * np.clip(np.nan_to_num(v, nan=0.0), 0.0, 1.0))[:, :3]
    out = (rgb * 255).round().astype(np.uint8)
    out[~np.isfinite(v)] = NO_STATUS
    return out


def turbo_css(stops: int = 6) -> str:
    """A CSS linear-gradient of the turbo ramp, for the legend's colour bar."""
    rgb = turbo(np.linspace(0.0, 1.0, stops))
    return "linear-gradient(90deg, " + ", ".join(to_hex(tuple(c)) for c in rgb) + ")"


def height_css() -> str:
    return (
        "linear-gradient(90deg, "
        + ", ".join(f"{to_hex(rgb)} {pos * 100:.0f}%" for pos, rgb in HEIGHT_STOPS)
        + ")"
    )


def for_lines(rgb: np.ndarray | tuple[int, int, int]) -> np.ndarray:
    """Colours to send for line segments and arrows so they show as ``rgb``.

    viser's client draws the colours of lines and arrows as linear values and then encodes
    them to sRGB, which washes them out (certified green came out mint, measured in
    Chromium); point colours are shown as sent. Decoding sRGB here cancels that.
    """
    c = np.asarray(rgb, float) / 255.0
    linear = np.where(c <= 0.04045, c / 12.92, ((c + 0.055) / 1.055) ** 2.4)
    return (linear * 255).round().astype(np.uint8)
