"""One trajectory evaluation: offset -> association -> alignment -> APE, RPE, KITTI drift.

This is the function the CLI and the service call. Every choice that changes the numbers
(alignment, poses used for it, max time difference, offset and whether it was estimated,
RPE pair selection) is stored in the result next to the numbers.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

from paloc.core.arrays import FloatArray
from paloc.core.trajectory import Trajectory
from paloc.eval.alignment import Alignment, compute_alignment
from paloc.eval.ape import APEResult, ape_per_axis, ape_relations
from paloc.eval.kitti_drift import kitti_drift
from paloc.eval.options import TrajectoryEvalOptions
from paloc.eval.pose_error import UNITS
from paloc.eval.rpe import RPEResult, rpe_relations
from paloc.eval.sync import Association, associate
from paloc.eval.time_offset import OffsetEstimate, estimate_time_offset

APE_RELATIONS = ("translation", "rotation_angle_deg", "full")
RPE_RELATIONS = ("translation", "rotation_angle_deg")


@dataclass
class TrajectoryEvaluation:
    options: TrajectoryEvalOptions
    association: Association
    alignment: Alignment
    offset_estimate: OffsetEstimate | None
    est_aligned: Trajectory  # matched estimate after alignment
    ape: dict[str, APEResult]
    ape_axes: dict[str, dict[str, float]]
    rpe: dict[str, list[RPEResult]]  # relation -> one result per delta
    kitti: dict[str, Any] = field(default_factory=dict)

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready body of the ``trajectory`` section of a report (no per-pose arrays)."""
        return {
            "options": self.options.to_dict(),
            "association": self.association.summary(),
            "time_offset": {
                "offset_s": self.association.offset,
                "estimated": self.offset_estimate is not None,
                **({"estimate": self.offset_estimate.to_dict()} if self.offset_estimate else {}),
            },
            "alignment": self.alignment.to_dict(),
            "ape": {rel: {"unit": UNITS[rel], **res.stats} for rel, res in self.ape.items()},
            "ape_translation_per_axis": self.ape_axes,
            "rpe": {
                rel: [
                    {
                        "delta": r.delta,
                        "delta_unit": r.delta_unit,
                        "all_pairs": r.all_pairs,
                        "pairs_from": "reference" if r.pairs_from_reference else "estimate",
                        "unit": UNITS[rel],
                        **r.stats,
                    }
                    for r in results
                ]
                for rel, results in self.rpe.items()
            },
            "kitti_drift": self.kitti,
        }


def evaluate_trajectories(
    ref: Trajectory, est: Trajectory, options: TrajectoryEvalOptions | None = None
) -> TrajectoryEvaluation:
    opts = options or TrajectoryEvalOptions()
    offset_estimate = None
    if opts.t_offset == "auto":
        offset_estimate = estimate_time_offset(ref, est, opts.align, opts.offset_search_s)
        offset = offset_estimate.offset
    else:
        offset = float(opts.t_offset)
    need = 3 if opts.align in ("se3", "sim3") else 1
    assoc = associate(ref, est, opts.t_max_diff, offset, min_matches=need, method=opts.sync)
    alignment = compute_alignment(assoc.ref, assoc.est, opts.align, opts.n_align)
    est_aligned = alignment.apply(assoc.est)
    ape_results = ape_relations(assoc.ref, est_aligned, APE_RELATIONS)
    rpe_results: dict[str, list[RPEResult]] = {rel: [] for rel in RPE_RELATIONS}
    for delta in opts.rpe_deltas:
        per_delta = rpe_relations(
            assoc.ref,
            est_aligned,
            RPE_RELATIONS,
            delta,
            opts.rpe_unit,
            opts.rpe_all_pairs,
            opts.rpe_pairs_from_reference,
            opts.rel_delta_tol,
        )
        for rel in RPE_RELATIONS:
            rpe_results[rel].append(per_delta[rel])
    kitti = kitti_drift(assoc.ref, est_aligned, opts.kitti_lengths)
    return TrajectoryEvaluation(
        opts,
        assoc,
        alignment,
        offset_estimate,
        est_aligned,
        ape_results,
        ape_axes=ape_per_axis(assoc.ref, est_aligned),
        rpe=rpe_results,
        kitti=kitti,
    )


def per_pose_table(ev: TrajectoryEvaluation) -> dict[str, FloatArray]:
    """Per matched pose arrays for plots and CSV export."""
    return {
        "t": ev.association.ref.timestamps,
        "ape_translation_m": ev.ape["translation"].error,
        "ape_rotation_deg": ev.ape["rotation_angle_deg"].error,
    }
