"""What the benchmark tests need: ground-truth runs published as a worker publishes them (a
trajectory, per-frame statuses, a report, a recorded scene, a log), estimates with a known
error and coverage, and users with tokens, in a service database and its storage."""

from __future__ import annotations

import io
import json
import zipfile
from datetime import timedelta
from pathlib import Path

import numpy as np

from helpers.db import add_run
from paloc_server import crud
from paloc_server.core.storage import Storage
from paloc_server.models import Artifact, RunAttempt, utcnow

PASS = {
    "verdict": "pass",
    "certified_coverage": 1.0,
    "frames": {"certified": 1},
    "longest_gap_s": 0,
}


def ground_truth(n: int = 300, t0: float = 100.0, bend: float = 3.0) -> np.ndarray:
    """TUM rows of a 10 Hz drive: 0.5 m a frame along x, weaving in y (150 m in all, so
    KITTI drift over 100 m is defined)."""
    k = np.arange(n)
    yaw = np.arctan2(bend * 0.05 * np.cos(0.05 * k), 0.5)
    return np.column_stack(
        [t0 + 0.1 * k, 0.5 * k, bend * np.sin(0.05 * k), np.ones(n), np.zeros(n), np.zeros(n),
         np.sin(yaw / 2), np.cos(yaw / 2)]
    )  # fmt: skip


def estimate(rows: np.ndarray, sigma: float, keep: float = 1.0, seed: int = 0) -> np.ndarray:
    """``rows`` with Gaussian position noise, cut to its first ``keep`` share of poses."""
    out = rows[: int(round(len(rows) * keep))].copy()
    out[:, 1:4] += np.random.default_rng(seed).normal(0, sigma, (len(out), 3))
    return out


def tum_text(rows: np.ndarray) -> str:
    return "".join(" ".join(f"{v:.9f}" for v in row) + "\n" for row in rows)


def zipped(files: dict[str, str]) -> bytes:
    buffer = io.BytesIO()
    with zipfile.ZipFile(buffer, "w") as archive:
        for name, text in files.items():
            archive.writestr(name, text)
    return buffer.getvalue()


def add_user(sessions, name: str, role: str = "member") -> str:  # type: ignore[no-untyped-def]
    """A user and an API token for them."""
    with sessions() as db:
        user = crud.create_user(db, username=name, role=role)
        token, _ = crud.issue_token(db, user=user, name="tests", lifetime=timedelta(days=1))
        db.commit()
    return token


def publish_into_service(service, username: str, rows: dict[str, np.ndarray]) -> dict[str, int]:  # type: ignore[no-untyped-def]
    """``publish_run`` into a running service's database and storage, one run per entry."""
    from paloc_server.core.config import Settings
    from paloc_server.core.db import make_engine, make_sessionmaker

    settings = Settings(data_dir=Path(service.env["PALOC_DATA_DIR"]))
    engine = make_engine(settings)
    try:
        sessions, storage = make_sessionmaker(engine), Storage(settings.storage_path)
        return {name: publish_run(sessions, storage, username, r) for name, r in rows.items()}
    finally:
        engine.dispose()


def publish_run(sessions, storage: Storage, username: str, rows: np.ndarray) -> int:  # type: ignore[no-untyped-def]
    """A succeeded run of ``username`` whose ground truth is ``rows`` (every frame
    certified), with the outputs a real run has; returns its id."""
    with sessions() as db:
        user = crud.user_by_name(db, username=username)
        marker = f"{rows[0, 1]:.6f}{len(rows)}{utcnow().timestamp()}"[:64]
        run = add_run(
            db, user, sha256=(marker, marker), names=("walk", "hall"),
            initial_pose=[0, 0, 1, 0, 0, 0, 1],
        )  # fmt: skip
        run.state, run.attempt, run.finished_at = "succeeded", 1, utcnow()
        run.quality_verdict, run.certified_coverage, run.quality = "pass", 1.0, PASS
        diagnostics = "frame,t,status\n" + "".join(
            f"{i},{t:.9f},certified\n" for i, t in enumerate(rows[:, 0])
        )
        outputs = {
            "trajectory_tum": ("trajectory.tum", tum_text(rows)),
            "diagnostics": ("diagnostics.csv", diagnostics),
            "report": ("run.json", json.dumps({"status": "finished", "quality": PASS})),
            "viewer_scene": ("scene.viser", "scene bytes"),
        }
        for kind, (filename, text) in outputs.items():
            key, sha = storage.put_bytes(text.encode(), suffix=Path(filename).suffix)
            db.add(Artifact(run_id=run.id, attempt=1, kind=kind, filename=filename,
                            media_type="text/plain", sha256=sha, size=len(text),
                            storage_key=key))  # fmt: skip
        log_key, _ = storage.put_bytes(b"frame 0 at x=0 y=0\n", suffix=".txt")
        db.add(RunAttempt(run_id=run.id, attempt=1, worker="w", outcome="succeeded",
                          finished_at=utcnow(), log_key=log_key))  # fmt: skip
        db.commit()
        return run.id
