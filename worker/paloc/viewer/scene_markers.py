"""The markers along a run's trajectory: the map factor's mode per pose, pose frames,
degeneracy ellipsoids and the weak direction of degenerate frames.

They say where the map constrained the pose and where it did not; all but the weak-direction
arrows start hidden (the trajectory's colour already tells the story). Their number is
bounded by the options and by the path's length (``path_spread``), so markers do not pile up
on a short path.

``SceneMarkers`` is a part of ``RunScene`` (``scene.py``), beside ``SceneLayers``: its
methods work on the attributes ``RunScene.__init__`` sets (``options``, ``stats``,
``origin``, ``positions``, ``wxyzs``, ``n``, ``run``, ``unit``, ``_scene``) and add their
nodes with ``_layer``.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from paloc.viewer import palette
from paloc.viewer.ellipsoids import degeneracy_ellipsoids, evenly, icosphere
from paloc.viewer.run_outputs import MAP_MODES
from paloc.viewer.scene_geometry import path_spread, weak_arrows


class SceneMarkers:
    """The markers' methods of ``RunScene``."""

    def _add_path_markers(self) -> None:
        """Every marker layer, in the order the scene sends them."""
        spread = path_spread(self.positions)
        self._add_mode_markers()
        self._add_pose_frames(spread)
        self._add_ellipsoids(spread)
        self._add_weak_arrows(spread)

    def _add_mode_markers(self) -> None:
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
                    self._scene.add_point_cloud(
                        f"/map_factor/{mode}",
                        self.positions[idx],
                        palette.MODE[mode],
                        point_size=0.8 * self.unit,
                        point_shape="circle",
                        precision="float32",
                        visible=mode == "skipped" and not certified,
                    ),
                )

    def _add_pose_frames(self, spread: Callable[[float], int]) -> None:
        """Coordinate frames at evenly spaced poses (hidden)."""
        unit = self.unit
        axes = evenly(np.arange(self.n), min(self.options.max_axes, spread(3.0 * unit)))
        self.stats.axes = len(axes)
        self._layer(
            "Pose frames",
            self._scene.add_batched_axes(
                "/poses",
                self.wxyzs[axes],
                self.positions[axes],
                axes_length=1.5 * unit,
                axes_radius=0.1 * unit,
                visible=False,
            ),
        )

    def _add_ellipsoids(self, spread: Callable[[float], int]) -> None:
        """The map factor's constraint per frame as an ellipsoid (hidden: the arrows of
        ``_add_weak_arrows`` say the same more plainly; the ellipsoids stay one click away)."""
        unit = self.unit
        count = min(self.options.max_ellipsoids, spread(3.0 * unit))
        ell = degeneracy_ellipsoids(self.run, radius=1.2 * unit, max_count=count)
        self.stats.ellipsoids = len(ell)
        if not len(ell):
            return
        vertices, faces = icosphere(2)
        self._layer(
            "Degeneracy ellipsoids",
            self._scene.add_batched_meshes_simple(
                "/degeneracy",
                vertices,
                faces,
                ell.wxyzs,
                ell.positions - self.origin,
                batched_scales=ell.scales,
                batched_colors=ell.colors,
                opacity=0.5,
                visible=False,
            ),
        )

    def _add_weak_arrows(self, spread: Callable[[float], int]) -> None:
        """An arrow along the weak direction of each degenerate frame (up to ``max_weak``)."""
        unit = self.unit
        count = min(self.options.max_weak, spread(4.0 * unit))
        arrows, _ = weak_arrows(self.run, 3.0 * unit, count)
        self.stats.weak_arrows = len(arrows)
        if not len(arrows):
            return
        self._layer(
            "Weak directions",
            self._scene.add_arrows(
                "/weak_directions",
                (arrows - self.origin).astype(np.float32),
                palette.for_lines(palette.WEAK_DIRECTION),
                shaft_radius=0.07 * unit,
                head_radius=0.22 * unit,
                head_length=0.5 * unit,
            ),
        )
