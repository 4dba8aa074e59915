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
means (``legend.py``). Large maps are sent with a level of detail (``lod.py``). The still
layers (maps, grid, odometry, SLAM overlay) are built by ``scene_layers``, the markers along
the trajectory by ``scene_markers``, the arrays they draw come from ``scene_geometry``, the
legend's content from ``scene_legend``, the limits and counts are in ``scene_options``.

Survey maps are often in UTM (1e6 m), where float32 (what the client draws with) is spaced
0.06-0.125 m apart; so far from the origin everything is shown relative to ``origin``, a round
point near the trajectory (``paloc.io.local_origin``), and only distances computed here in
float64 use the true coordinates.
"""

from __future__ import annotations

import numpy as np

from paloc.io.local_origin import local_origin
from paloc.viewer import frame_values, palette
from paloc.viewer.axes import BODY_AXES_PX, add_axes
from paloc.viewer.current_scan import CurrentScan
from paloc.viewer.legend import Legend, send
from paloc.viewer.run_outputs import RunOutputs
from paloc.viewer.scene_geometry import (
    merged_lines,
    polyline,
    prefix_blocks,
    scene_unit,
    segment_colors,
    step_blocks,
    step_frames,
)
from paloc.viewer.scene_layers import SceneLayers
from paloc.viewer.scene_legend import scene_legend
from paloc.viewer.scene_markers import SceneMarkers
from paloc.viewer.scene_options import SceneOptions, SceneStats
from paloc.viewer.slam_overlay import SlamOverlay


class RunScene(SceneLayers, SceneMarkers):
    """Scene nodes of one run inside ``server``; ``show_until(k)`` moves it to pose ``k``."""

    def __init__(
        self,
        server,
        run: RunOutputs,
        options: SceneOptions | None = None,
        prior_points: np.ndarray | None = None,
        slam: SlamOverlay | None = None,
    ):
        self._init_state(server, run, options, slam)
        self._set_camera(server, self.positions)
        self._add_maps(prior_points)
        self._add_odometry()
        self._add_path_markers()
        self._plan_steps()
        if slam is not None:
            self._add_slam(self._scene, slam)
        self._add_trajectory()
        self._add_body()
        self._add_current_scan()
        self.k = 0
        send(server, self.legend())

    def _init_state(
        self, server, run: RunOutputs, options: SceneOptions | None, slam: SlamOverlay | None
    ) -> None:
        """The run and what every layer is drawn with: positions relative to ``origin`` (see
        the module's note on UTM) and the scene's length ``unit``."""
        self.run = run
        self.slam = slam
        self.options = options or SceneOptions()
        self.stats = SceneStats()
        self.layers: dict[str, list] = {}  # GUI label -> node handles, for visibility toggles
        self._server = server
        self._scene = server.scene
        self._prior: np.ndarray | None = None  # the whole map (under the ceiling), true coordinates
        self._near = None
        self.lod_radius = 0.0
        traj = run.trajectory
        self.n = len(traj)
        self.origin = local_origin(traj.positions)
        self.stats.origin = tuple(float(v) for v in self.origin)
        self.positions = traj.positions - self.origin  # what is drawn
        self.wxyzs = traj.quaternions_wxyz
        self.unit = scene_unit(self.positions)

    def _add_maps(self, prior_points: np.ndarray | None) -> None:
        """The prior map, the run's assembled map, and the grid at the prior map's floor."""
        below = self._below_ceiling(self.run.trajectory.positions)
        map_z = None
        if prior_points is not None:
            map_z = self._add_prior_map(below(prior_points))
        assembled = self.run.assembled_map
        if assembled is not None and len(assembled):
            self._add_assembled_map(below(assembled), prior_points)
        self._add_grid(self._scene, self.positions, map_z)

    # -- the moving parts: growing trajectory, body frame, current scan -------------------------
    def _plan_steps(self) -> None:
        """The poses each animation step ends at (``step_frames``), and the frame counts the
        legend states."""
        self.frames = step_frames(self.n, self.options.max_steps)
        self.stats.steps = len(self.frames) - 1
        self.stats.status_counts = {
            s: int((self.run.diagnostics.status == s).sum()) for s in palette.STATUS
        }

    def _add_trajectory(self) -> None:
        """The growing trajectory: one hidden node per aligned block of steps (``step_blocks``),
        in the default colouring; ``show_until`` shows a few blocks and the tail after them."""
        default = (
            frame_values.SLAM_ERROR
            if self.slam is not None
            else frame_values.default_colouring(self.run)
        )
        self.colouring = self._colouring(self.options.colour_by or default)
        segments = polyline(self.positions)
        self._colors = colors = segment_colors(self.colouring.colors)
        self._blocks = {
            (a, size): self._scene.add_line_segments(
                f"/trajectory/steps_{a:03d}_{a + size:03d}",
                *self._block_lines(segments, colors, a, size),
                thickness=self.options.line_px,
                thickness_units="screen",
                visible=False,
            )
            for a, size in step_blocks(self.stats.steps)
        }
        self._segments = segments
        self._tail = None

    def _add_body(self) -> None:
        """The body frame, moved to the pose shown."""
        self.body = add_axes(
            self._scene, "/body", 4.0 * self.unit, BODY_AXES_PX, self.positions[0], self.wxyzs[0]
        )

    def _add_current_scan(self) -> None:
        """The scan of the frame shown, when the run saved scans; cut at the map's ceiling."""
        self.scan = None
        scans, traj = self.run.scans, self.run.trajectory
        if scans is None or not len(scans.frames):
            return
        ceiling = None
        if self.options.ceiling is not None:  # as the map's (``_below_ceiling``), in drawn z
            ceiling = float(traj.positions[:, 2].max()) + self.options.ceiling - self.origin[2]
        self.scan = CurrentScan(self._scene, scans, self.positions, traj.quaternions, ceiling)
        self._layer("Current scan", self.scan.handle)
        self.scan.show(0)

    def _block_lines(
        self, segments: np.ndarray, colors: np.ndarray, start: int, size: int
    ) -> tuple[np.ndarray, np.ndarray]:
        """Segments and colours of the steps [start, start + size), runs of one colour merged
        (``merged_lines``) within a twentieth of the scene's unit: below a pixel at the
        starting view."""
        a, b = int(self.frames[start]), int(self.frames[start + size])
        vertices = (
            np.vstack([segments[a:b, 0], segments[b - 1 : b, 1]]) if b > a else segments[:0, 0]
        )
        return merged_lines(vertices, colors[a:b], 0.05 * self.unit)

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

    def colour_by(self, name: str) -> None:
        """Recolour the trajectory (one of ``colourings``) and its legend."""
        self.colouring = self._colouring(name)
        self._colors = segment_colors(self.colouring.colors)
        for (a, size), block in self._blocks.items():  # runs of one colour change with it
            block.points, block.colors = self._block_lines(self._segments, self._colors, a, size)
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
        if self.scan is not None:
            self.scan.show(k)
        self.k = k
