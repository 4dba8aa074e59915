"""The simulator's exact ground truth of a simulated sequence, and a run's ATE against it.

A sequence from ``paloc simulate`` comes with the exact body pose at every scan stamp
(``gt_scans.tum``, in the world frame, which is the prior map's frame). The demo
(``paloc serve --demo``) stores that file beside its sequence and names it in the sequence's
``info`` (``simulator_ground_truth``); a run of that sequence is then scored against it on
request (``GET /runs/{id}/simulator-truth``) by our own evaluator (``paloc.eval``): nearest
stamps within 10 ms, no alignment (the engine's trajectory is in the map's frame, as the
simulator's), translation APE. It is computed each time (a few milliseconds for the demo's
200 poses) from the stored trajectory, so it always matches the run's published output.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from paloc_server.core.storage import Storage
from paloc_server.models import Sequence

TRUTH_FILE = "gt_scans.tum"
INFO_KEY = "simulator_ground_truth"


def register_truth(storage: Storage, sequence: Sequence, directory: Path) -> bool:
    """Store ``directory``'s ``gt_scans.tum`` and name it in ``sequence.info``; False when
    there is none (not a simulated sequence)."""
    path = directory / TRUTH_FILE
    if not path.is_file():
        return False
    key, digest = storage.put_file(path, suffix=".tum")
    entry = {"file": TRUTH_FILE, "sha256": digest, "storage_key": key}
    if (sequence.info or {}).get(INFO_KEY) != entry:
        sequence.info = {**(sequence.info or {}), INFO_KEY: entry}  # a new dict: tracked
    return True


def truth_path(storage: Storage, sequence: Sequence) -> Path | None:
    entry = (sequence.info or {}).get(INFO_KEY)
    if not isinstance(entry, dict) or not entry.get("storage_key"):
        return None
    path = storage.path(entry["storage_key"])
    return path if path.is_file() else None


def ate_against_truth(reference: Path, estimate: Path) -> dict[str, Any]:
    """Translation APE of ``estimate`` against the simulator's ``reference`` (TUM files)."""
    from paloc.eval.options import TrajectoryEvalOptions
    from paloc.eval.trajectory_eval import evaluate_trajectories
    from paloc.io.trajectory_io import read_trajectory

    ref, est = read_trajectory(reference, "tum"), read_trajectory(estimate, "tum")
    options = TrajectoryEvalOptions(align="none", t_offset=0.0)
    ev = evaluate_trajectories(ref, est, options)
    stats = ev.ape["translation"].stats
    return {
        "reference": f"the simulator's exact ground truth ({TRUTH_FILE})",
        "alignment": "none",
        "max_time_diff_s": options.t_max_diff,
        "poses": ev.association.n_matched,
        "estimate_poses": len(est),
        **{f"{name}_m": stats[name] for name in ("rmse", "mean", "median", "max")},
    }
