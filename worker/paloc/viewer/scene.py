"""Build the 3D scene of a run in a viser server, and move it through time.

The same scene serves the recording (``recording.py``, played back with viser's timeline) and
the live server (``live.py``, driven by a frame slider). Time is shown by a moving body frame
and a growing trajectory. The trajectory is sent once up front as line-segment nodes over
aligned power-of-two blocks of animation steps (``prefix_blocks``): any drawn prefix is a
handful of visible nodes (at most log2(steps) + 1), and advancing a step toggles the visibility
of a few of them instead of re-sending the polyline, so the file grows as steps x log2(steps),
not quadratically. Each visible node is a draw call, and software WebGL pays dearly for each
one (docs/viewer.md, "Where the frame time goes"): one node per step cost more than the map.

What the scene is for: seeing at a glance which stretches of the trajectory are ground
truth. The trajectory is thick and coloured by the quality verdict (or a per-frame value),
the map is small points coloured by height that stay in the background, degenerate frames
carry arrows along their weak direction, and a legend over the view says what each colour
means (``legend.py``). Large maps are sent with a level of detail (``lod.py``). The arrays
it draws come from ``scene_geometry``, its legend's content from ``scene_legend``, its limits
and counts are in ``scene_options``.

Survey maps are often in UTM (1e6 m), where float32 (what the client draws with) is spaced
0.06-0.125 m apart; so far from the origin everything is shown relative to ``origin``, a round
point near the trajectory (``paloc.io.local_origin``), and only distances computed here in
float64 use the true coordinates.
"""

from __future__ import annotations

import numpy as np

from paloc.io.local_origin import local_origin
from paloc.viewer import frame_values, palette
from paloc.viewer.downsample import bounded_downsample
from paloc.viewer.ellipsoids import degeneracy_ellipsoids, evenly, icosphere
from paloc.viewer.error_colors import error_colors
from paloc.viewer.legend import Legend, send
from paloc.viewer.lod import lod_downsample
from paloc.viewer.run_outputs import MAP_MODES, RunOutputs
from paloc.viewer.scene_geometry import (
    camera_view,
    errors_of,
    grid_segments,
    path_spread,
    point_spacing,
    polyline,
    prefix_blocks,
    scene_unit,
    segment_colors,
    step_blocks,
    step_frames,
    weak_arrows,
)
from paloc.viewer.scene_legend import scene_legend
from paloc.viewer.scene_options import SceneOptions, SceneStats
from paloc.viewer.slam_overlay import SlamOverlay


class RunScene:
    """Scene nodes of one run inside ``server``; ``show_until(k)`` moves it to pose ``k``."""

    def __init__(
        self,
        server,
        run: RunOutputs,
        options: SceneOptions | None = None,
        prior_points: np.ndarray | None = None,
        slam: SlamOverlay | None = None,
    ):
        self.run = run
        self.slam = slam
        self.options = opt = options or SceneOptions()
        self.stats = SceneStats()
        self.layers: dict[str, list] = {}  # GUI label -> node handles, for visibility toggles
        self._server = server
        self._scene = scene = server.scene
        self._prior: np.ndarray | None = None  # the whole map (under the ceiling), true coordinates
        self._near = None
        self.lod_radius = 0.0
        traj = run.trajectory
        self.n = n = len(traj)
        self.origin = origin = local_origin(traj.positions)
        self.stats.origin = tuple(float(v) for v in origin)
        self.positions = positions = traj.positions - origin  # what is drawn
        self.wxyzs = traj.quaternions_wxyz
        self.unit = unit = scene_unit(positions)
        self._set_camera(server, positions)

        below = self._below_ceiling(traj.positions)
        map_z = None
        if prior_points is not None:
            map_z = self._add_prior_map(below(prior_points))
        if run.assembled_map is not None and len(run.assembled_map):
            pts, voxel = bounded_downsample(below(run.assembled_map), opt.max_assembled_points)
            if prior_points is not None:
                colors = error_colors(prior_points, pts, opt.error_clip)
            else:
                colors = np.tile(np.array(palette.TRAJECTORY, np.uint8), (len(pts), 1))
            self.stats.assembled_points = len(pts)
            # the prior map by height is the backdrop; the run's own map is there to check
            self._layer(
                "Assembled map (error)",
                scene.add_point_cloud(
                    "/assembled_map",
                    pts - origin,
                    colors,
                    point_size=self._point_size(voxel, pts),
                    precision="float32",
                    point_shading="flat",
                    visible=prior_points is None,
                ),
            )
        self._add_grid(scene, positions, map_z)

        if run.odometry is not None and len(run.odometry) > 1:
            self._layer(
                "Odometry",
                scene.add_line_segments(
                    "/odometry",
                    polyline(run.odometry.positions - origin),
                    palette.for_lines(palette.ODOMETRY),
                    thickness=opt.odometry_px,
                    thickness_units="screen",
                ),
            )
        self._add_mode_markers(scene, unit)

        spread = path_spread(positions)
        axes = evenly(np.arange(n), min(opt.max_axes, spread(3.0 * unit)))
        self.stats.axes = len(axes)
        self._layer(
            "Pose frames",
            scene.add_batched_axes(
                "/poses",
                self.wxyzs[axes],
                positions[axes],
                axes_length=1.5 * unit,
                axes_radius=0.1 * unit,
                visible=False,
            ),
        )
        ell = degeneracy_ellipsoids(
            run, radius=1.2 * unit, max_count=min(opt.max_ellipsoids, spread(3.0 * unit))
        )
        self.stats.ellipsoids = len(ell)
        if len(ell):
            vertices, faces = icosphere(2)
            # the arrows below say the same more plainly; the ellipsoids stay one click away
            self._layer(
                "Degeneracy ellipsoids",
                scene.add_batched_meshes_simple(
                    "/degeneracy",
                    vertices,
                    faces,
                    ell.wxyzs,
                    ell.positions - origin,
                    batched_scales=ell.scales,
                    batched_colors=ell.colors,
                    opacity=0.5,
                    visible=False,
                ),
            )
        arrows, _ = weak_arrows(run, 3.0 * unit, min(opt.max_weak, spread(4.0 * unit)))
        self.stats.weak_arrows = len(arrows)
        if len(arrows):
            self._layer(
                "Weak directions",
                scene.add_arrows(
                    "/weak_directions",
                    (arrows - origin).astype(np.float32),
                    palette.for_lines(palette.WEAK_DIRECTION),
                    shaft_radius=0.07 * unit,
                    head_radius=0.22 * unit,
                    head_length=0.5 * unit,
                ),
            )

        # growing trajectory: one hidden node per step; the tail covers poses between steps
        self.frames = step_frames(n, opt.max_steps)
        self.stats.steps = len(self.frames) - 1
        self.stats.status_counts = {
            s: int((run.diagnostics.status == s).sum()) for s in palette.STATUS
        }
        if slam is not None:
            self._add_slam(scene, slam)
        default = (
            frame_values.SLAM_ERROR if slam is not None else frame_values.default_colouring(run)
        )
        self.colouring = self._colouring(opt.colour_by or default)
        segments = polyline(positions)
        self._colors = colors = segment_colors(self.colouring.colors)
        self._blocks = {
            (a, size): scene.add_line_segments(
                f"/trajectory/steps_{a:03d}_{a + size:03d}",
                *self._block_lines(segments, colors, a, size),
                thickness=opt.line_px,
                thickness_units="screen",
                visible=False,
            )
            for a, size in step_blocks(self.stats.steps)
        }
        self._segments = segments
        self._tail = None
        self.body = scene.add_frame(
            "/body",
            axes_length=4.0 * unit,
            axes_radius=0.25 * unit,
            origin_radius=0.5 * unit,
            position=positions[0],
            wxyz=self.wxyzs[0],
        )
        self.k = 0
        send(server, self.legend())

    def _block_lines(
        self, segments: np.ndarray, colors: np.ndarray, start: int, size: int
    ) -> tuple[np.ndarray, np.ndarray]:
        """Segments and colours of the steps [start, start + size)."""
        a, b = int(self.frames[start]), int(self.frames[start + size])
        return segments[a:b], colors[a:b]

    # -- layers ---------------------------------------------------------------------------------
    def _point_size(self, voxel: float, points: np.ndarray | None = None) -> float:
        """Small points: 40 % of the spacing they stand for (the voxel, or the map's own
        spacing when it was not downsampled), so surfaces read as surfaces and the squares
        do not merge into a wash."""
        if self.options.map_point_size is not None:
            return self.options.map_point_size
        spacing = voxel if voxel > 0 else point_spacing(points)
        return float(np.clip(0.4 * spacing, 0.01, 0.05))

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
        """A ground grid (1 m cells, 10 m sections) under the trajectory, at the map's floor
        when there is a map, and the map frame's axes. The grid is plain line segments:
        viser's own grid is a full-screen shader that software WebGL draws at 2 fps."""
        if map_z is not None and len(map_z):
            ground = float(np.percentile(map_z, 1))
        else:
            ground = float(positions[:, 2].min()) - 1.0
        self.stats.ground_z = ground
        lo, hi = positions[:, :2].min(axis=0), positions[:, :2].max(axis=0)
        size = 10.0 * np.ceil((hi - lo + 10.0) / 10.0)
        centre = (lo + hi) / 2
        cells, sections = grid_segments(centre, size, ground - 0.01)
        colors = np.concatenate(
            [
                np.broadcast_to(palette.for_lines(rgb), (len(segs), 2, 3))
                for segs, rgb in ((cells, palette.GRID_CELL), (sections, palette.GRID_SECTION))
            ]
        )
        # one node, so one draw call: cells and sections differ by their vertex colours
        self._layer(
            "Grid",
            scene.add_line_segments(
                "/grid",
                np.concatenate([cells, sections]),
                colors,
                thickness=1.0,
                thickness_units="screen",
            ),
        )
        axes_at = (
            np.zeros(3)
            if (np.abs(centre) < size / 2).all()
            else np.array([*(centre - size / 2), 0.0])
        )
        axes_at[2] = ground
        self._layer(
            "Map axes",
            scene.add_frame(
                "/map_axes",
                axes_length=max(1.0, 3.0 * self.unit),
                axes_radius=0.06 * max(1.0, 3.0 * self.unit),
                origin_radius=0.0,
                position=tuple(axes_at),
            ),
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
        server.initial_camera.look_at = tuple(float(v) for v in look_at)
        server.initial_camera.position = tuple(float(v) for v in position)
        server.initial_camera.up = (0.0, 0.0, 1.0)

    def _add_mode_markers(self, scene, unit: float) -> None:
        modes = self.run.diagnostics.mode
        certified = self.run.diagnostics.has_status
        for mode in MAP_MODES:
            idx = np.flatnonzero(modes == mode)
            self.stats.mode_counts[mode] = len(idx)
            if len(idx):
                # the trajectory's colour already tells the story; markers would hide the
                # line, so only the rare skipped poses of a run without a verdict are marked
                self._layer(
                    f"Map factor: {mode}",
                    scene.add_point_cloud(
                        f"/map_factor/{mode}",
                        self.positions[idx],
                        palette.MODE[mode],
                        point_size=0.8 * unit,
                        point_shape="circle",
                        precision="float32",
                        visible=mode == "skipped" and not certified,
                    ),
                )

    # -- colours and legend ---------------------------------------------------------------------
    @property
    def colourings(self) -> tuple[str, ...]:
        """What the trajectory can be coloured by in this scene."""
        extra = (frame_values.SLAM_ERROR,) if self.slam is not None else ()
        return (*extra, *frame_values.COLOURINGS)

    def _colouring(self, name: str) -> frame_values.Colouring:
        if name == frame_values.SLAM_ERROR:
            if self.slam is None:
                raise ValueError("no SLAM trajectory was scored in this scene")
            errors = self.slam.gt_errors(self.n)
            return frame_values.Colouring(name, self.slam.colors(errors), 0.0, self.slam.clip, "m")
        return frame_values.colouring(self.run, name)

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

    def colour_by(self, name: str) -> None:
        """Recolour the trajectory (one of ``colourings``) and its legend."""
        self.colouring = self._colouring(name)
        self._colors = segment_colors(self.colouring.colors)
        for (a, size), block in self._blocks.items():
            block.colors = self._block_lines(self._segments, self._colors, a, size)[1]
        if self._tail is not None:
            start = int(self.frames[max(int(np.searchsorted(self.frames, self.k, "right")) - 1, 0)])
            self._tail.colors = self._colors[start : self.k]
        send(self._server, self.legend())

    def legend(self) -> Legend:
        """What the colours mean, for the scene's current state."""
        return scene_legend(self)

    def show_until(self, k: int) -> None:
        """Body frame at pose ``k``, trajectory drawn up to it. Unchanged nodes send nothing."""
        k = int(np.clip(k, 0, self.n - 1))
        done = int(np.searchsorted(self.frames, k, side="right")) - 1  # steps fully drawn
        shown = set(prefix_blocks(max(done, 0)))
        for block, handle in self._blocks.items():
            handle.visible = block in shown  # handles send only changes
        start = int(self.frames[max(done, 0)])
        if k > start:
            if self._tail is None:
                self._tail = self._scene.add_line_segments(
                    "/trajectory/tail",
                    self._segments[start:k],
                    self._colors[start:k],
                    thickness=self.options.line_px,
                    thickness_units="screen",
                )
            else:
                self._tail.points = self._segments[start:k]
                self._tail.colors = self._colors[start:k]
                self._tail.visible = True
        elif self._tail is not None and self._tail.visible:
            self._tail.visible = False
        self.body.position = self.positions[k]
        self.body.wxyz = self.wxyzs[k]
        self.k = k
