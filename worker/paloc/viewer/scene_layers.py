"""The still layers of a run's scene: the prior map (height colours, level of detail, the
full-resolution patch where the user looks), the run's assembled map coloured by its error,
the ground grid and the map axes, the odometry, the scored SLAM trajectory and its map, and
the initial camera. The markers along the trajectory are ``scene_markers``'.

``SceneLayers`` is a part of ``RunScene`` (``scene.py``): its methods work on the attributes
``RunScene.__init__`` sets (``options``, ``stats``, ``origin``, ``positions``, ``run``,
``unit``, ``layers``, ``_scene``, ``_prior``, ``_near``).
"""

from __future__ import annotations

import numpy as np

from paloc.viewer import palette
from paloc.viewer.axes import MAP_AXES_PX, add_axes
from paloc.viewer.downsample import bounded_downsample
from paloc.viewer.error_colors import error_colors
from paloc.viewer.grid import add_grid
from paloc.viewer.lod import lod_downsample
from paloc.viewer.scene_geometry import (
    camera_view,
    errors_of,
    map_point_size,
    merged_lines,
    polyline,
    segment_colors,
)
from paloc.viewer.scene_options import SceneOptions
from paloc.viewer.slam_overlay import SlamOverlay


class SceneLayers:
    """The layers' methods of ``RunScene``."""

    view_distance: float | None = None  # m from the starting camera to its target

    # -- layers ---------------------------------------------------------------------------------
    def _point_size(self, voxel: float, points: np.ndarray | None = None) -> float:
        """The option's size, or ``map_point_size`` for this level of detail and view."""
        if self.options.map_point_size is not None:
            return self.options.map_point_size
        return map_point_size(voxel, points, self.view_distance)

    def _add_prior_map(self, points: np.ndarray) -> np.ndarray:
        """The prior map, densest near the trajectory, coloured by height; returns its z.

        Two levels of detail: the map shown at start fits ``max_map_points``; a finer one
        (``max_detail_points``, hidden) can be switched on to look closer."""
        opt = self.options
        extent = float(np.linalg.norm(np.ptp(self.positions[:, :2], axis=0)))
        self.lod_radius = radius = opt.lod_radius or max(8.0, 0.3 * extent)
        self._prior = points
        anchors = self.run.trajectory.positions
        pts, lod = lod_downsample(points, anchors, opt.max_map_points, radius)
        lo, hi = palette.height_range(pts[:, 2])
        self.stats.prior_points, self.stats.prior_voxel, self.stats.lod = len(pts), lod.voxel, lod
        self.stats.height_range = (lo, hi)
        self._layer(
            "Prior map (height)",
            self._scene.add_point_cloud(
                "/prior_map",
                pts - self.origin,
                palette.height_colors(pts[:, 2], lo, hi),
                point_size=self._point_size(lod.voxel, pts),
                precision="float32",
                point_shading="flat",
            ),
        )
        if opt.max_detail_points > len(pts) and len(points) > len(pts):
            fine, fine_lod = lod_downsample(points, anchors, opt.max_detail_points, radius)
            self.stats.detail_points = len(fine)
            self._layer(
                "Prior map, more detail (slower)",
                self._scene.add_point_cloud(
                    "/prior_map_detail",
                    fine - self.origin,
                    palette.height_colors(fine[:, 2], lo, hi),
                    point_size=self._point_size(fine_lod.voxel, fine),
                    precision="float32",
                    point_shading="flat",
                    visible=False,
                ),
            )
        return pts[:, 2] - self.origin[2]

    def _add_assembled_map(self, points: np.ndarray, prior_points: np.ndarray | None) -> None:
        """The run's own map, coloured by its distance to the prior map (``error_colors``).
        Hidden when there is a prior map: the prior map by height is the backdrop, the run's
        map is there to check."""
        opt = self.options
        pts, voxel = bounded_downsample(points, opt.max_assembled_points)
        if prior_points is not None:
            colors = error_colors(prior_points, pts, opt.error_clip)
        else:
            colors = np.tile(np.array(palette.TRAJECTORY, np.uint8), (len(pts), 1))
        self.stats.assembled_points = len(pts)
        self._layer(
            "Assembled map (error)",
            self._scene.add_point_cloud(
                "/assembled_map",
                pts - self.origin,
                colors,
                point_size=self._point_size(voxel, pts),
                precision="float32",
                point_shading="flat",
                visible=prior_points is None,
            ),
        )

    def _add_odometry(self) -> None:
        """The odometry alone, thin and in one colour: one run, a few segments
        (``merged_lines``)."""
        odometry = self.run.odometry
        if odometry is None or len(odometry) <= 1:
            return
        colors = np.broadcast_to(palette.for_lines(palette.ODOMETRY), (len(odometry) - 1, 2, 3))
        self._layer(
            "Odometry",
            self._scene.add_line_segments(
                "/odometry",
                *merged_lines(odometry.positions - self.origin, colors, 0.05 * self.unit),
                thickness=self.options.odometry_px,
                thickness_units="screen",
            ),
        )

    def detail_near(self, centre: np.ndarray, radius: float | None = None) -> int:
        """Send the prior map at its full resolution within ``radius`` (horizontal; default
        the level of detail's inner radius) of ``centre`` (drawn coordinates), replacing the
        previous such patch; voxel-downsampled only beyond ``max_detail_points``. The map
        sent at start fits the point budget; this keeps every point of it reachable where
        the user looks. Returns the points sent."""
        if self._prior is None or not len(self._prior):
            return 0
        radius = radius or self.lod_radius
        centre = np.asarray(centre, float)[:2] + self.origin[:2]
        near = self._prior[((self._prior[:, :2] - centre) ** 2).sum(axis=1) <= radius**2]
        if self._near is not None:
            self._near.remove()
            self._near, self.stats.near_points = None, 0
        if not len(near):
            return 0
        budget = self.options.max_detail_points or SceneOptions.max_detail_points
        pts, voxel = bounded_downsample(near, budget)
        lo, hi = self.stats.height_range
        self._near = self._scene.add_point_cloud(
            "/prior_map_near",
            pts - self.origin,
            palette.height_colors(pts[:, 2], lo, hi),
            point_size=self._point_size(voxel, pts),
            precision="float32",
            point_shading="flat",
        )
        self.stats.near_points = len(pts)
        return len(pts)

    def _add_grid(self, scene, positions: np.ndarray, map_z: np.ndarray | None) -> None:
        """A ground grid (1 m cells as dots, 10 m sections as lines) under the trajectory, at
        the map's floor when there is a map, and the map frame's axes. viser's own grid is a
        full-screen shader that software WebGL draws at 2 fps."""
        if map_z is not None and len(map_z):
            ground = float(np.percentile(map_z, 1))
        else:
            ground = float(positions[:, 2].min()) - 1.0
        self.stats.ground_z = ground
        lo, hi = positions[:, :2].min(axis=0), positions[:, :2].max(axis=0)
        size = 10.0 * np.ceil((hi - lo + 10.0) / 10.0)
        centre = (lo + hi) / 2
        # one node per kind, so two draw calls (``grid.py``: why the cells are dots)
        handles, self.stats.grid_cell = add_grid(scene, centre, size, ground - 0.01)
        for handle in handles:
            self._layer("Grid", handle)
        axes_at = (
            np.zeros(3)
            if (np.abs(centre) < size / 2).all()
            else np.array([*(centre - size / 2), 0.0])
        )
        axes_at[2] = ground
        self._layer(
            "Map axes",
            add_axes(scene, "/map_axes", max(1.0, 3.0 * self.unit), MAP_AXES_PX, axes_at),
        )

    def _below_ceiling(self, positions: np.ndarray):
        """Filter for map points under the ceiling option (to look into a building from above;
        the map is gravity-aligned, z up). Identity without the option."""
        if self.options.ceiling is None:
            return lambda points: points
        top = float(positions[:, 2].max()) + self.options.ceiling
        return lambda points: points[points[:, 2] <= top]

    def _layer(self, label: str, handle) -> None:
        self.layers.setdefault(label, []).append(handle)

    def _set_camera(self, server, positions: np.ndarray) -> None:
        """Frame the whole trajectory (``camera_view``)."""
        look_at, position = camera_view(positions)
        self.view_distance = float(np.linalg.norm(position - look_at))
        server.initial_camera.look_at = tuple(float(v) for v in look_at)
        server.initial_camera.position = tuple(float(v) for v in position)
        server.initial_camera.up = (0.0, 0.0, 1.0)

    def _add_slam(self, scene, slam: SlamOverlay) -> None:
        """The SLAM trajectory (aligned) and its map, coloured by their errors."""
        pts = slam.estimate.positions - self.origin
        colors = segment_colors(slam.colors(slam.errors))
        self._layer(
            f"SLAM: {slam.label}",
            scene.add_line_segments(
                "/slam/trajectory",
                polyline(pts),
                colors,
                thickness=self.options.line_px - 2,
                thickness_units="screen",
            ),
        )
        if slam.map_points is not None:
            shown, voxel = bounded_downsample(slam.map_points, self.options.max_assembled_points)
            if slam.map_errors is not None:
                errors = errors_of(shown, slam.map_points, slam.map_errors)
                colors = palette.turbo(errors / slam.map_clip)
            else:
                colors = np.tile(np.array(palette.NO_STATUS, np.uint8), (len(shown), 1))
            self.stats.slam_map_points = len(shown)
            self._layer(
                f"SLAM map: {slam.label} (error)",
                scene.add_point_cloud(
                    "/slam/map",
                    shown - self.origin,
                    colors,
                    point_size=self._point_size(voxel, shown),
                    precision="float32",
                    point_shading="flat",
                ),
            )
