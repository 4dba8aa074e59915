"""A scored SLAM result in the run's scene: both trajectories coloured by the error, and the
SLAM map coloured by its accuracy against the prior map (the error-coloured map of ACC/COM).

The scoring is the evaluator's own (``paloc.eval``: association, alignment, APE), so the
colours are exactly the errors ``paloc eval`` reports. The SLAM trajectory is drawn after its
alignment, in the map frame; each ground-truth pose that was matched takes the error of its
match, the others stay grey. The map's colour is each SLAM map point's distance to the prior
map (what ACC averages), after the same alignment.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from paloc.core.trajectory import Trajectory
from paloc.viewer import palette


@dataclass
class SlamOverlay:
    label: str
    estimate: Trajectory  # the matched SLAM poses after the alignment (map frame)
    errors: np.ndarray  # (M,) APE translation per matched pose, m
    gt_index: np.ndarray  # (M,) ground-truth pose of each match
    rmse: float
    clip: float  # m shown as full red: the 95th percentile of the errors
    map_points: np.ndarray | None = None  # SLAM map after the alignment
    map_errors: np.ndarray | None = None  # (K,) distance to the prior map, m
    map_clip: float = 0.2  # m shown as full red on the map (as the run's assembled map)

    def gt_errors(self, n: int) -> np.ndarray:
        """The error per ground-truth pose (NaN where no SLAM pose was matched)."""
        out = np.full(n, np.nan)
        out[self.gt_index] = self.errors
        return out

    def colors(self, errors: np.ndarray) -> np.ndarray:
        return palette.turbo(np.asarray(errors) / self.clip)


def score_slam(
    ground_truth: Trajectory,
    slam_path: str | Path,
    align: str = "se3",
    max_diff: float = 0.02,
    slam_map: np.ndarray | None = None,
    prior_points: np.ndarray | None = None,
    label: str | None = None,
    map_clip: float = 0.2,
) -> SlamOverlay:
    """Score ``slam_path`` against ``ground_truth`` and keep what the scene colours by."""
    from paloc.eval.options import TrajectoryEvalOptions
    from paloc.eval.trajectory_eval import evaluate_trajectories
    from paloc.io.trajectory_io import read_trajectory
    from paloc.viewer.error_colors import distances_to

    slam = read_trajectory(slam_path)
    ev = evaluate_trajectories(
        ground_truth, slam, TrajectoryEvalOptions(align=align, t_max_diff=max_diff)
    )
    errors = np.asarray(ev.ape["translation"].error, float)
    clip = max(float(np.percentile(errors, 95)), 1e-3)
    overlay = SlamOverlay(
        label or Path(slam_path).stem,
        ev.est_aligned,
        errors,
        ev.association.ref_index,
        float(np.sqrt(np.mean(errors**2))),
        clip,
    )
    if slam_map is not None and len(slam_map):
        T = ev.alignment.matrix
        pts = np.asarray(slam_map, float) @ T[:3, :3].T + T[:3, 3]
        overlay.map_points, overlay.map_clip = pts, map_clip
        if prior_points is not None:
            overlay.map_errors = distances_to(prior_points, pts, clip=map_clip)
    return overlay
