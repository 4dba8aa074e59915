"""A succeeded run's ground truth at the stamps, in the frame and format a client asks for,
and its certificate.

The run's stored outputs are linked into a scratch run directory and handed to the core's
``deliver`` with the sequence's stored bag (its IMU and /tf_static); a result of several files
(KITTI's poses and times, an MCAP bag directory) comes back as one zip. The certificate names
the inputs as they were uploaded (file name, size, sha256), not by their storage keys.
"""

from __future__ import annotations

import json
import zipfile
from pathlib import Path

from sqlalchemy.orm import Session

from paloc.export.certificate import certificate_html
from paloc.export.deliver import SUFFIX, ExportRequest, deliver
from paloc_server import crud
from paloc_server.core.config import Settings
from paloc_server.core.storage import Storage
from paloc_server.crud import ConflictError
from paloc_server.models import PriorMap, Run, Sequence
from paloc_server.services.run_report import visible_report

RUN_FILES = {  # artifact kind -> the engine's file name
    "trajectory_tum": "trajectory.tum",
    "covariance_npy": "covariance.npy",
    "diagnostics": "diagnostics.csv",
    "report": "run.json",
}


def linked_run_dir(
    db: Session, storage: Storage, settings: Settings, run: Run, scratch: Path
) -> Path:
    """The run's stored outputs as an engine run directory under ``scratch``: symlinks, and
    the report as the user may see it (no server path can reach a page or a file header)."""
    run_dir = scratch / "run"
    run_dir.mkdir()
    for kind, name in RUN_FILES.items():
        artifact = crud.artifact_of(db, run_id=run.id, kind=kind)
        if artifact is None:
            continue
        stored = storage.path(artifact.storage_key)
        if kind == "report":
            report = visible_report(db, storage, settings, run, stored)
            (run_dir / name).write_text(json.dumps(report))
        else:
            (run_dir / name).symlink_to(stored)
    if not (run_dir / "trajectory.tum").exists():
        raise ConflictError(f"run {run.id} has no trajectory yet ({run.state})")
    return run_dir


def export_trajectory(
    db: Session,
    storage: Storage,
    settings: Settings,
    run: Run,
    request: ExportRequest,
    scratch: Path,
) -> tuple[Path, str]:
    """(file to send, its download name) under ``scratch``."""
    run_dir = linked_run_dir(db, storage, settings, run, scratch)
    sequence = db.get(Sequence, run.sequence_id)
    if request.bag is None and sequence is not None:
        request.bag = storage.path(sequence.storage_key)
    request.source = f"run {run.id}" + (f" ({sequence.filename})" if sequence is not None else "")
    stem = f"run{run.id}_ground_truth_{request.frame}"
    out = scratch / "out" / f"{stem}{SUFFIX[request.fmt]}"
    delivery = deliver(run_dir, out, request)
    if len(delivery.files) == 1 and delivery.files[0].is_file():
        return delivery.files[0], out.name
    bundle = scratch / f"{stem}.zip"
    with zipfile.ZipFile(bundle, "w", zipfile.ZIP_DEFLATED) as zf:
        for path in delivery.files:
            members = sorted(path.rglob("*")) if path.is_dir() else [path]
            for member in members:
                if member.is_file():
                    zf.write(member, member.relative_to(out.parent))
    return bundle, bundle.name


def certificate_page(
    db: Session, storage: Storage, settings: Settings, run: Run, scratch: Path
) -> str:
    run_dir = linked_run_dir(db, storage, settings, run, scratch)
    sequence, prior = db.get(Sequence, run.sequence_id), db.get(PriorMap, run.map_id)
    inputs = [
        (role, item.filename, f"{item.size / 1e6:.1f} MB", item.sha256)
        for role, item in (("bag", sequence), ("map", prior))
        if item is not None
    ]
    title = f"run {run.id}" + (f", {sequence.filename}" if sequence is not None else "")
    return certificate_html(run_dir, inputs, title)
