"""What a run's scene may send (``SceneOptions``) and what it sent (``SceneStats``).

The recording, the live server, ``paloc view`` and the service's jobs set the same limits
(points, steps, markers) and read back the same counts; they live here, apart from the scene
that uses them.
"""

from __future__ import annotations

from dataclasses import dataclass, field

from paloc.viewer.lod import LodInfo


@dataclass
class SceneOptions:
    # prior map points drawn at start, after the level-of-detail downsampling: software WebGL
    # pays ~4 us of CPU per point per redraw whatever its size (docs/viewer.md), so 10 k
    # points are ~40 ms of the 100 ms a redraw may take at 20 fps on two cores; the detail
    # layer (hidden) and the full detail around the view (live) have more
    max_map_points: int = 10_000
    max_detail_points: int = 300_000  # 0: no detail layer
    max_assembled_points: int = 200_000  # error-coloured assembled map
    error_clip: float = 0.2  # m; distance shown as full red
    max_steps: int = 100  # animation steps (trajectory in power-of-two blocks of steps)
    max_axes: int = 150  # coordinate frames along the trajectory
    max_ellipsoids: int = 150
    max_weak: int = 120  # degenerate frames that get weak-direction arrows
    line_px: float = 7.0  # trajectory thickness in screen pixels
    odometry_px: float = 2.0
    ceiling: float | None = None  # m above the highest pose: map points higher are not shown
    colour_by: str | None = None  # one of frame_values.COLOURINGS; None: certification
    lod_radius: float | None = None  # m around the trajectory at full detail; None: auto
    map_point_size: float | None = None  # m; None: from the level of detail's voxel


@dataclass
class SceneStats:
    prior_points: int = 0
    prior_voxel: float = 0.0
    detail_points: int = 0  # the hidden finer level of detail
    near_points: int = 0  # full-detail map around the view, sent on request (live server)
    slam_map_points: int = 0
    lod: LodInfo = field(default_factory=LodInfo)
    assembled_points: int = 0
    axes: int = 0
    ellipsoids: int = 0
    weak_arrows: int = 0
    steps: int = 0
    mode_counts: dict[str, int] = field(default_factory=dict)
    status_counts: dict[str, int] = field(default_factory=dict)
    height_range: tuple[float, float] = (0.0, 0.0)  # m, true z of the map colour ramp's ends
    ground_z: float = 0.0  # m, drawn z of the grid
    grid_cell: float | None = 1.0  # m between the grid's dots; None: sections only
    origin: tuple[float, float, float] = (0.0, 0.0, 0.0)  # subtracted from every coordinate
