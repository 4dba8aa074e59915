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
means (``legend.py``). Large maps are sent with a level of detail (``lod.py``).

Survey maps are often in UTM (1e6 m), where float32 (what the client draws with) is spaced
0.06-0.125 m apart; so far from the origin everything is shown relative to ``origin``, a round
point near the trajectory (``paloc.io.local_origin``), and only distances computed here in
float64 use the true coordinates.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from paloc.io.local_origin import local_origin
from paloc.viewer import frame_values, palette
from paloc.viewer.downsample import bounded_downsample
from paloc.viewer.ellipsoids import degeneracy_ellipsoids, evenly, icosphere
from paloc.viewer.error_colors import error_colors
from paloc.viewer.legend import Entry, Legend, send
from paloc.viewer.lod import LodInfo, lod_downsample
from paloc.viewer.run_outputs import MAP_MODES, RunOutputs
from paloc.viewer.slam_overlay import SlamOverlay


@dataclass
class SceneOptions:
    # prior map points drawn at start, after the level-of-detail downsampling: software WebGL
    # pays ~4 us of CPU per point per frame (docs/viewer.md), so 20 k points are ~80 ms; the
    # detail layer (hidden) and the full detail around the view (live) have more
    max_map_points: int = 20_000
    max_detail_points: int = 300_000  # 0: no detail layer
    max_assembled_points: int = 200_000  # error-coloured assembled map
    error_clip: float = 0.2  # m; distance shown as full red
    max_steps: int = 100  # animation steps (trajectory chunks); 3 messages per step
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
    origin: tuple[float, float, float] = (0.0, 0.0, 0.0)  # subtracted from every coordinate


def polyline(points: np.ndarray) -> np.ndarray:
    """(N, 3) vertices -> (N-1, 2, 3) float32 segments for ``add_line_segments``."""
    p = np.asarray(points, dtype=np.float32)
    return np.stack([p[:-1], p[1:]], axis=1)


def step_frames(n: int, max_steps: int) -> np.ndarray:
    """Pose indices where animation steps end, 0 first and n-1 last (at most max_steps + 1)."""
    return np.unique(np.linspace(0, n - 1, max(1, min(max_steps, n - 1)) + 1).round().astype(int))


def prefix_blocks(done: int) -> list[tuple[int, int]]:
    """(start, size) blocks of steps tiling steps [0, done), largest first, each aligned to its
    own power-of-two size: the binary digits of ``done``, so at most log2(done) + 1 blocks."""
    blocks, start = [], 0
    for level in range(int(done).bit_length() - 1, -1, -1):
        if done >> level & 1:
            blocks.append((start, 1 << level))
            start += 1 << level
    return blocks


def step_blocks(steps: int) -> list[tuple[int, int]]:
    """Every block that a prefix of ``steps`` steps is drawn with (``prefix_blocks``)."""
    return sorted({b for done in range(1, steps + 1) for b in prefix_blocks(done)})


def scene_unit(positions: np.ndarray) -> float:
    """A length (m) for marker sizes: about 1 % of the trajectory's extent."""
    diag = float(np.linalg.norm(np.ptp(positions, axis=0)))
    return float(np.clip(diag / 100.0, 0.05, 2.0))


def path_spread(positions: np.ndarray):
    """count(spacing): how many markers fit along the path ``spacing`` metres apart (>= 2)."""
    length = float(np.linalg.norm(np.diff(positions, axis=0), axis=1).sum())
    return lambda spacing: max(2, int(length / spacing))


def point_spacing(points: np.ndarray | None, sample: int = 2000) -> float:
    """Median nearest-neighbour distance of a sample of ``points`` (m); 0.03 without."""
    if points is None or len(points) < 2:
        return 0.03
    from scipy.spatial import cKDTree

    pick = points[np.linspace(0, len(points) - 1, min(sample, len(points))).astype(int)]
    d, _ = cKDTree(points).query(pick, k=2)
    return float(np.median(d[:, 1]))


def _errors_of(shown: np.ndarray, points: np.ndarray, errors: np.ndarray) -> np.ndarray:
    """The errors of ``points`` carried to their downsampled ``shown`` points (nearest)."""
    if len(shown) == len(points):
        return errors
    from scipy.spatial import cKDTree

    _, idx = cKDTree(points).query(shown, k=1, workers=1)
    return errors[idx]


def segment_colors(pose_colors: np.ndarray) -> np.ndarray:
    """(N, 3) per pose -> (N-1, 2, 3) per segment: a segment takes the colour of the pose it
    leads to, so a bridged stretch is coloured from its first bridged frame. In the values
    the client needs to show them (``palette.for_lines``)."""
    return np.repeat(palette.for_lines(pose_colors[1:])[:, None], 2, axis=1)


def weak_arrows(run: RunOutputs, length: float, max_count: int) -> tuple[np.ndarray, np.ndarray]:
    """Double arrows along each flagged (weak) body axis of up to ``max_count`` degenerate
    frames: ((M, 2, 3) start/end in the run's coordinates, (M,) frame index)."""
    from scipy.spatial.transform import Rotation

    flagged = run.diagnostics.flagged
    idx = evenly(np.flatnonzero([bool(f) for f in flagged]), max_count)
    if not len(idx):
        return np.zeros((0, 2, 3)), idx
    rot = Rotation.from_quat(run.trajectory.quaternions[idx]).as_matrix()
    starts, ends, frames = [], [], []
    for j, k in enumerate(idx):
        for axis in sorted(set(str(flagged[k])) & set("xyz")):
            d = rot[j][:, "xyz".index(axis)] * length
            p = run.trajectory.positions[k]
            starts += [p, p]
            ends += [p + d, p - d]
            frames += [k, k]
    return np.stack([np.array(starts), np.array(ends)], axis=1), np.array(frames)


def grid_segments(
    centre: np.ndarray, size: np.ndarray, z: float, cell: float = 1.0, section: float = 10.0
) -> tuple[np.ndarray, np.ndarray]:
    """(cell lines, section lines) as (K, 2, 3) float32 segments of a ``size`` grid at
    height ``z``, lines on multiples of ``cell`` (sections on multiples of ``section``)."""
    lo, hi = centre - size / 2, centre + size / 2
    cells, sections = [], []
    for axis in (0, 1):
        other = 1 - axis
        for v in np.arange(np.ceil(lo[axis] / cell) * cell, hi[axis] + 1e-9, cell):
            a, b = np.zeros(3), np.zeros(3)
            a[axis] = b[axis] = v
            a[other], b[other] = lo[other], hi[other]
            a[2] = b[2] = z
            on_section = abs(v / section - round(v / section)) < 1e-6
            (sections if on_section else cells).append((a, b))

    def pack(lines: list) -> np.ndarray:
        return np.array(lines, np.float32).reshape(-1, 2, 3)

    return pack(cells), pack(sections)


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
        """Frame the whole trajectory: looking at its bounding box's centre from the south-
        west, 40 degrees above the horizon, far enough that the box fits the view."""
        lo, hi = positions.min(axis=0), positions.max(axis=0)
        centre = (lo + hi) / 2
        radius = max(float(np.linalg.norm(hi - lo)) / 2, 4.0)  # rooms too
        distance = 0.85 * radius / np.tan(np.radians(50.0) / 2)  # the client's default fov
        elev, azim = np.radians(40.0), np.radians(-120.0)
        direction = np.array(
            [np.cos(elev) * np.cos(azim), np.cos(elev) * np.sin(azim), np.sin(elev)]
        )
        server.initial_camera.look_at = tuple(float(v) for v in centre)
        server.initial_camera.position = tuple(float(v) for v in centre + distance * direction)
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
                errors = _errors_of(shown, slam.map_points, slam.map_errors)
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
        run, c, stats = self.run, self.colouring, self.stats
        verdict = run.quality.get("verdict")
        title = "Trajectory: " + (f"verdict {verdict}" if verdict else c.name)
        legend = Legend(title)
        hexc = palette.to_hex
        if c.name == frame_values.CERTIFICATION:
            legend.section(
                "trajectory colour: certification",
                [
                    Entry(
                        s, f"{s} ({stats.status_counts.get(s, 0)} frames)", hexc(rgb), shape="line"
                    )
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
                f"SLAM {self.slam.label}: ATE RMSE {self.slam.rmse * 100:.1f} cm",
                [
                    Entry(
                        "slam-error",
                        "position error (both trajectories)",
                        gradient=palette.turbo_css(),
                        shape="bar",
                        low="0 m",
                        high=f"{self.slam.clip:.3g} m",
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
            other.append(
                Entry(
                    "map-height",
                    "prior map height",
                    gradient=palette.height_css(),
                    shape="bar",
                    low=f"{round(lo, 1) + 0.0:.1f} m",
                    high=f"{round(hi, 1) + 0.0:.1f} m",
                )
            )
        if stats.slam_map_points:
            other.append(
                Entry(
                    "slam-map-error",
                    "SLAM map: distance to prior map (ACC)",
                    gradient=palette.turbo_css(),
                    shape="bar",
                    low="0 m",
                    high=f"{self.slam.map_clip:.3g} m",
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
                    high=f"{self.options.error_clip:g} m",
                )
            )
        legend.section("scene", other)
        legend.note = "grid: 1 m cells, 10 m sections; axes x red, y green, z blue"
        return legend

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
