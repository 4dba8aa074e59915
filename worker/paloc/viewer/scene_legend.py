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
    run, c, stats = scene.run, scene.colouring, scene.stats
    verdict = run.quality.get("verdict")
    title = "Trajectory: " + (f"verdict {verdict}" if verdict else c.name)
    legend = Legend(title)
    hexc = palette.to_hex
    if c.name == frame_values.CERTIFICATION:
        legend.section(
            "trajectory colour: certification",
            [
                Entry(s, f"{s} ({stats.status_counts.get(s, 0)} frames)", hexc(rgb), shape="line")
                for s, rgb in palette.STATUS.items()
            ],
        )
    elif c.name == frame_values.MAP_FACTOR:
        legend.section(
            "trajectory colour: map factor",
            [
                Entry(m, f"{m} ({stats.mode_counts.get(m, 0)} frames)", hexc(rgb), shape="line")
                for m, rgb in palette.MODE.items()
            ],
        )
    elif c.name == frame_values.SLAM_ERROR:
        legend.section(
            f"SLAM {scene.slam.label}: ATE RMSE {scene.slam.rmse * 100:.1f} cm",
            [
                Entry(
                    "slam-error",
                    "position error (both trajectories)",
                    gradient=palette.turbo_css(),
                    shape="bar",
                    low="0 m",
                    high=f"{scene.slam.clip:.3g} m",
                ),
            ],
        )
    else:
        legend.section(
            f"trajectory colour: {c.name}",
            [
                Entry(
                    f"trajectory-{c.name}",
                    c.name,
                    gradient=palette.turbo_css(),
                    shape="bar",
                    low=frame_values.format_value(c.low, c.unit),
                    high=frame_values.format_value(c.high, c.unit),
                )
            ],
        )
    other = []
    if run.odometry is not None:
        other.append(Entry("odometry", "odometry alone", hexc(palette.ODOMETRY), shape="line"))
    if scene.scan is not None:
        other.append(Entry("current-scan", "the frame's own scan", hexc(palette.CURRENT_SCAN)))
    if stats.weak_arrows:
        other.append(
            Entry(
                "weak-direction",
                "weak direction of a degenerate frame",
                hexc(palette.WEAK_DIRECTION),
            )
        )
    if stats.prior_points:
        lo, hi = stats.height_range
        other.append(height_entry(lo, hi))
    if stats.slam_map_points:
        other.append(
            Entry(
                "slam-map-error",
                "SLAM map: distance to prior map (ACC)",
                gradient=palette.turbo_css(),
                shape="bar",
                low="0 m",
                high=f"{scene.slam.map_clip:.3g} m",
            )
        )
    if stats.assembled_points:
        other.append(
            Entry(
                "assembled-error",
                "run's map: distance to prior (hidden)",
                gradient=palette.turbo_css(),
                shape="bar",
                low="0 m",
                high=f"{scene.options.error_clip:g} m",
            )
        )
    legend.section("scene", other)
    legend.note = f"grid: {grid_words(stats.grid_cell)}; axes x red, y green, z blue"
    return legend
