"""Run outputs: which engine files become which artifact kinds, and publishing them.

Files are stored by content first; the artifact rows are inserted in the same transaction
that moves the run to ``succeeded`` under its lease, so a run has one complete result or none.
"""

from __future__ import annotations

import mimetypes
import re
from pathlib import Path

from paloc_server.core.storage import Storage
from paloc_server.models import Artifact

KINDS = {
    "trajectory.tum": "trajectory_tum",
    "trajectory.kitti": "trajectory_kitti",
    "times.txt": "kitti_times",
    "odometry.tum": "odometry_tum",
    "diagnostics.csv": "diagnostics",
    "map.pcd": "assembled_map",
    "scans.npz": "frame_scans",
    "run.json": "report",
    "report.json": "report",
    "scene.json": "viewer_scene",
    "scene.viser": "viewer_scene",
}
REQUIRED = ("trajectory_tum",)
MEDIA = {
    ".tum": "text/plain",
    ".kitti": "text/plain",
    ".csv": "text/csv",
    ".pcd": "application/octet-stream",
    ".json": "application/json",
    ".txt": "text/plain",
    ".npz": "application/octet-stream",
}


def kind_of(path: Path) -> str:
    if path.name in KINDS:
        return KINDS[path.name]
    if path.suffix == ".csv":
        return "diagnostics" if "diag" in path.stem else re.sub(r"\W", "_", path.stem)
    if path.suffix in (".pcd", ".ply"):
        return "assembled_map"
    return re.sub(r"\W", "_", path.name)


def media_type(path: Path) -> str:
    guessed = mimetypes.guess_type(path.name)[0]
    return MEDIA.get(path.suffix) or guessed or "application/octet-stream"


def store_outputs(storage: Storage, out_dir: Path, run_id: int, attempt: int) -> list[Artifact]:
    """Store every output file; raises ValueError if a required one is missing."""
    artifacts: dict[str, Artifact] = {}
    for path in sorted(p for p in out_dir.rglob("*") if p.is_file()):
        kind = kind_of(path.relative_to(out_dir))
        if kind in artifacts:
            kind = re.sub(r"\W", "_", str(path.relative_to(out_dir)))
        key, digest = storage.put_file(path, suffix=path.suffix)
        artifacts[kind] = Artifact(
            run_id=run_id,
            attempt=attempt,
            kind=kind,
            filename=path.name,
            media_type=media_type(path),
            sha256=digest,
            size=path.stat().st_size,
            storage_key=key,
        )
    missing = [k for k in REQUIRED if k not in artifacts]
    if missing:
        raise ValueError(f"the engine wrote no {', '.join(missing)}")
    return list(artifacts.values())
