"""The legend of a run's scene: what the trajectory's colouring and every other layer mean.

The legend panel itself (``legend``) knows nothing of runs; this module fills it from the
scene's current state: the colouring of the trajectory with its frame counts or its range, and
an entry for each layer the scene holds (odometry, weak directions, the map's height ramp, the
SLAM and assembled maps' errors).
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from paloc.viewer import frame_values, palette
from paloc.viewer.legend import Entry, Legend

if TYPE_CHECKING:
    from paloc.viewer.scene import RunScene


def grid_words(cell: float | None) -> str:
    """What the grid's marks stand for, as the legend says it."""
    dots = f"dots every {cell:g} m, " if cell else ""
    return f"{dots}lines every 10 m"


def height_entry(lo: float, hi: float) -> Entry:
    """The prior map's height colour bar, from ``lo`` to ``hi`` m."""
    return Entry(
        "map-height",
        "prior map height",
        gradient=palette.height_css(),
        shape="bar",
        low=f"{round(lo, 1) + 0.0:.1f} m",
        high=f"{round(hi, 1) + 0.0:.1f} m",
    )


def scene_legend(scene: RunScene) -> Legend:
    """What the colours mean, for the scene's current state."""
    verdict = scene.run.quality.get("verdict")
    legend = Legend("Trajectory: " + (f"verdict {verdict}" if verdict else scene.colouring.name))
    legend.section(*trajectory_section(scene))
    legend.section("scene", layer_entries(scene))
    legend.note = f"grid: {grid_words(scene.stats.grid_cell)}; axes x red, y green, z blue"
    return legend


def trajectory_section(scene: RunScene) -> tuple[str, list[Entry]]:
    """The heading and entries of the trajectory's current colouring."""
    c, stats = scene.colouring, scene.stats
    if c.name == frame_values.CERTIFICATION:
        return "trajectory colour: certification", _counted(palette.STATUS, stats.status_counts)
    if c.name == frame_values.MAP_FACTOR:
        return "trajectory colour: map factor", _counted(palette.MODE, stats.mode_counts)
    if c.name == frame_values.SLAM_ERROR:
        slam = scene.slam
        return f"SLAM {slam.label}: ATE RMSE {slam.rmse * 100:.1f} cm", [
            _turbo_bar("slam-error", "position error (both trajectories)", f"{slam.clip:.3g} m")
        ]
    low, high = (frame_values.format_value(v, c.unit) for v in (c.low, c.high))
    return f"trajectory colour: {c.name}", [_turbo_bar(f"trajectory-{c.name}", c.name, high, low)]


def layer_entries(scene: RunScene) -> list[Entry]:
    """An entry for each other layer the scene holds, in the order the legend lists them."""
    run, stats, hexc = scene.run, scene.stats, palette.to_hex
    other = []
    if run.odometry is not None:
        other.append(Entry("odometry", "odometry alone", hexc(palette.ODOMETRY), shape="line"))
    if scene.scan is not None:
        other.append(Entry("current-scan", "the frame's own scan", hexc(palette.CURRENT_SCAN)))
    if stats.weak_arrows:
        weak = "weak direction of a degenerate frame"
        other.append(Entry("weak-direction", weak, hexc(palette.WEAK_DIRECTION)))
    if stats.prior_points:
        lo, hi = stats.height_range
        other.append(height_entry(lo, hi))
    if stats.slam_map_points:
        acc = "SLAM map: distance to prior map (ACC)"
        other.append(_turbo_bar("slam-map-error", acc, f"{scene.slam.map_clip:.3g} m"))
    if stats.assembled_points:
        hidden = "run's map: distance to prior (hidden)"
        other.append(_turbo_bar("assembled-error", hidden, f"{scene.options.error_clip:g} m"))
    return other


def _counted(colours: dict[str, tuple[int, int, int]], counts: dict[str, int]) -> list[Entry]:
    """One line entry per value with its colour and how many frames have it."""
    return [
        Entry(key, f"{key} ({counts.get(key, 0)} frames)", palette.to_hex(rgb), shape="line")
        for key, rgb in colours.items()
    ]


def _turbo_bar(key: str, label: str, high: str, low: str = "0 m") -> Entry:
    """A colour bar of the turbo ramp from ``low`` to ``high``."""
    return Entry(key, label, gradient=palette.turbo_css(), shape="bar", low=low, high=high)
