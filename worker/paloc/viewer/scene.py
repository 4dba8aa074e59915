"""Build the 3D scene of a run in a viser server, and move it through time.

The same scene serves the recording (``recording.py``, played back with viser's timeline) and
the live server (``live.py``, driven by a frame slider). Time is shown by a moving body frame
and a growing trajectory; the trajectory is split into one line-segment node per animation
step, all sent once up front, so advancing a step is a visibility toggle of one node instead of
re-sending the whole polyline: the file then grows linearly, not quadratically, with the steps.

Survey maps are often in UTM (1e6 m), where float32 (what the client draws with) is spaced
0.06-0.125 m apart; so far from the origin everything is shown relative to ``origin``, a round
point near the trajectory (``paloc.io.local_origin``), and only distances computed here in
float64 use the true coordinates.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from paloc.io.local_origin import local_origin
from paloc.viewer import palette
from paloc.viewer.downsample import bounded_downsample
from paloc.viewer.ellipsoids import degeneracy_ellipsoids, evenly, icosphere
from paloc.viewer.error_colors import error_colors
from paloc.viewer.run_outputs import MAP_MODES, RunOutputs


@dataclass
class SceneOptions:
    max_map_points: int = 300_000  # prior map, after bounded voxel downsampling
    max_assembled_points: int = 200_000  # error-coloured assembled map
    error_clip: float = 0.2  # m; distance shown as full red
    max_steps: int = 100  # animation steps (trajectory chunks); 3 messages per step
    max_axes: int = 150  # coordinate frames along the trajectory
    max_ellipsoids: int = 150
    line_px: float = 4.0  # trajectory thickness in screen pixels
    ceiling: float | None = None  # m above the highest pose: map points higher are not shown


@dataclass
class SceneStats:
    prior_points: int = 0
    prior_voxel: float = 0.0
    assembled_points: int = 0
    axes: int = 0
    ellipsoids: int = 0
    steps: int = 0
    mode_counts: dict[str, int] = field(default_factory=dict)
    origin: tuple[float, float, float] = (0.0, 0.0, 0.0)  # subtracted from every coordinate


def polyline(points: np.ndarray) -> np.ndarray:
    """(N, 3) vertices -> (N-1, 2, 3) float32 segments for ``add_line_segments``."""
    p = np.asarray(points, dtype=np.float32)
    return np.stack([p[:-1], p[1:]], axis=1)


def step_frames(n: int, max_steps: int) -> np.ndarray:
    """Pose indices where animation steps end, 0 first and n-1 last (at most max_steps + 1)."""
    return np.unique(np.linspace(0, n - 1, max(1, min(max_steps, n - 1)) + 1).round().astype(int))


def scene_unit(positions: np.ndarray) -> float:
    """A length (m) for marker sizes: about 1 % of the trajectory's extent."""
    diag = float(np.linalg.norm(np.ptp(positions, axis=0)))
    return float(np.clip(diag / 100.0, 0.05, 2.0))


def path_spread(positions: np.ndarray):
    """count(spacing): how many markers fit along the path ``spacing`` metres apart (>= 2)."""
    length = float(np.linalg.norm(np.diff(positions, axis=0), axis=1).sum())
    return lambda spacing: max(2, int(length / spacing))


class RunScene:
    """Scene nodes of one run inside ``server``; ``show_until(k)`` moves it to pose ``k``."""

    def __init__(
        self,
        server,
        run: RunOutputs,
        options: SceneOptions | None = None,
        prior_points: np.ndarray | None = None,
    ):
        self.run = run
        self.options = opt = options or SceneOptions()
        self.stats = SceneStats()
        self.layers: dict[str, list] = {}  # GUI label -> node handles, for visibility toggles
        self._scene = scene = server.scene
        traj = run.trajectory
        self.n = n = len(traj)
        self.origin = origin = local_origin(traj.positions)
        self.stats.origin = tuple(float(v) for v in origin)
        self.positions = positions = traj.positions - origin  # what is drawn
        self.wxyzs = traj.quaternions_wxyz
        self.unit = unit = scene_unit(positions)
        self._set_camera(server, positions)

        below = self._below_ceiling(traj.positions)
        if prior_points is not None:
            pts, voxel = bounded_downsample(below(prior_points), opt.max_map_points)
            pts = pts - origin
            self.stats.prior_points, self.stats.prior_voxel = len(pts), voxel
            self._layer(
                "Prior map",
                scene.add_point_cloud(
                    "/prior_map",
                    pts,
                    palette.PRIOR_MAP,
                    point_size=max(voxel, 0.04),
                    precision="float32",
                ),
            )
        if run.assembled_map is not None and len(run.assembled_map):
            pts, voxel = bounded_downsample(below(run.assembled_map), opt.max_assembled_points)
            if prior_points is not None:
                colors = error_colors(prior_points, pts, opt.error_clip)
            else:
                colors = np.tile(np.array(palette.TRAJECTORY, np.uint8), (len(pts), 1))
            self.stats.assembled_points = len(pts)
            self._layer(
                "Assembled map (error)",
                scene.add_point_cloud(
                    "/assembled_map",
                    pts - origin,
                    colors,
                    point_size=max(voxel, 0.05),
                    precision="float32",
                ),
            )

        if run.odometry is not None and len(run.odometry) > 1:
            self._layer(
                "Odometry",
                scene.add_line_segments(
                    "/odometry",
                    polyline(run.odometry.positions - origin),
                    palette.ODOMETRY,
                    thickness=opt.line_px,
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
            ),
        )
        ell = degeneracy_ellipsoids(
            run, radius=1.2 * unit, max_count=min(opt.max_ellipsoids, spread(3.0 * unit))
        )
        self.stats.ellipsoids = len(ell)
        if len(ell):
            vertices, faces = icosphere(2)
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
                ),
            )

        # growing trajectory: one hidden node per step; the tail covers poses between steps
        self.frames = step_frames(n, opt.max_steps)
        self.stats.steps = len(self.frames) - 1
        segments = polyline(positions)
        # a segment takes the mode of the pose it leads to, so a partial stretch shows amber
        colors = np.repeat(palette.mode_colors(run.diagnostics.mode)[1:, None], 2, axis=1)
        self._colors = colors
        self._chunks = [
            scene.add_line_segments(
                f"/trajectory/step_{i:03d}",
                segments[a:b],
                colors[a:b],
                thickness=opt.line_px,
                thickness_units="screen",
                visible=False,
            )
            for i, (a, b) in enumerate(zip(self.frames[:-1], self.frames[1:], strict=True))
        ]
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
        """Look at the trajectory from above and behind its start, the whole path in view."""
        centre = positions.mean(axis=0)
        diag = max(float(np.linalg.norm(np.ptp(positions, axis=0))), 8.0)  # rooms too
        server.initial_camera.look_at = tuple(centre)
        server.initial_camera.position = tuple(centre + diag * np.array([-0.3, -0.5, 0.45]))
        server.initial_camera.up = (0.0, 0.0, 1.0)

    def _add_mode_markers(self, scene, unit: float) -> None:
        modes = self.run.diagnostics.mode
        for mode in MAP_MODES:
            idx = np.flatnonzero(modes == mode)
            self.stats.mode_counts[mode] = len(idx)
            if len(idx):
                # the trajectory's colour already tells the mode; markers would hide the line
                # and the ellipsoids, so only the rare skipped poses are marked at start
                self._layer(
                    f"Map factor: {mode}",
                    scene.add_point_cloud(
                        f"/map_factor/{mode}",
                        self.positions[idx],
                        palette.MODE[mode],
                        point_size=0.8 * unit,
                        point_shape="circle",
                        precision="float32",
                        visible=mode == "skipped",
                    ),
                )

    def show_until(self, k: int) -> None:
        """Body frame at pose ``k``, trajectory drawn up to it. Unchanged nodes send nothing."""
        k = int(np.clip(k, 0, self.n - 1))
        done = int(np.searchsorted(self.frames, k, side="right")) - 1  # steps fully drawn
        for i, chunk in enumerate(self._chunks):
            chunk.visible = i < done  # handles send only changes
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
