"""The quality verdict's pieces on their own, fast: an engine report to run columns (what the
worker publishes and what the backfill of earlier runs reads), filtering and sorting the run
list by verdict on SQLite and PostgreSQL, the CLI's exit codes, and the certified poses a
score uses. The whole path with the real engine is in test_server_quality.py."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest
from sqlalchemy import select

from helpers.db import new_run
from paloc.commands.verdict import EXIT_DEGRADED, EXIT_FAIL, check_min_coverage, verdict_exit
from paloc.core.trajectory import Trajectory, TrajectoryError
from paloc.errors import ConfigError
from paloc_server import crud
from paloc_server.api.routes.runs import list_runs
from paloc_server.commands.score import ground_truth_warning
from paloc_server.core.storage import Storage
from paloc_server.models import Artifact, Run, User
from paloc_server.services.run_quality import backfill, quality_fields
from paloc_server.services.scoring import ground_truth_poses


def engine_quality(verdict: str, coverage: float, bridged: tuple[int, int] | None = None) -> dict:
    """A ``run.json`` quality block of 100 frames at 10 Hz, as the engine writes it."""
    segments = []
    if bridged:
        a, b = bridged
        segments.append(
            {
                "status": "bridged",
                "frames": [a, b],
                "t": [a / 10, b / 10],
                "seconds": (b - a + 1) / 10,
                "reason": "no trusted map registration",
            }
        )
    certified = round(coverage * 100)
    return {
        "verdict": verdict,
        "certified_coverage": coverage,
        "frames": {"certified": certified, "bridged": 100 - certified, "lost": 0},
        "longest_gap_s": (100 - certified) / 10,
        "longest_bridged_s": (100 - certified) / 10,
        "longest_lost_s": 0.0,
        "segments": segments,
        "reasons": [] if verdict == "pass" else [f"certified coverage {coverage * 100:.1f} %"],
        "thresholds": {"pass_coverage": 0.99, "pass_max_gap_s": 5.0, "degraded_coverage": 0.9},
    }


def test_a_report_becomes_the_run_columns() -> None:
    fields = quality_fields({"status": "finished", "quality": engine_quality("degraded", 0.92)})
    assert fields["engine_status"] == "finished" and fields["quality_verdict"] == "degraded"
    assert fields["certified_coverage"] == 0.92
    assert fields["longest_gap_s"] == pytest.approx(0.8)
    assert fields["quality"]["frames"]["bridged"] == 8 and fields["quality"]["ended_early"] is None
    partial = quality_fields(
        {"status": "partial", "error": "frame 49: the factor graph cannot be solved",
         "quality": engine_quality("fail", 0.4)}
    )  # fmt: skip
    assert partial["engine_status"] == "partial" and partial["quality_verdict"] == "fail"
    assert partial["quality"]["ended_early"] == "frame 49: the factor graph cannot be solved"


@pytest.mark.parametrize(
    "report",
    [
        None,
        {"status": "finished"},  # an engine that certifies nothing
        {"status": "finished", "quality": {"verdict": "great", "certified_coverage": 1.0}},
        {"status": "finished", "quality": {**engine_quality("pass", 1.0), "certified_coverage": 2}},
    ],
    ids=["no report", "no quality", "unknown verdict", "coverage above 1"],
)
def test_a_report_without_a_readable_verdict_has_none(report: dict | None) -> None:
    fields = quality_fields(report)
    assert fields["engine_status"] == "finished"
    assert fields["quality_verdict"] is None and fields["quality"] is None


def publish(sessions, quality: dict | None) -> int:  # type: ignore[no-untyped-def]
    """A run claimed and finished as the worker does, with the verdict of ``quality``."""
    ident = new_run(sessions)
    with sessions() as db:
        attempt = crud.claim_run(db, run_id=ident, worker="w")
        report = {"status": "finished", **({"quality": quality} if quality else {})}
        fields = quality_fields(report)
        assert crud.finish_run(
            db,
            run_id=ident,
            attempt=attempt,
            state="succeeded",
            error=None,
            progress={"stage": "done"},
            result=fields,
        )
        db.commit()
    return ident


def test_the_run_list_filters_and_sorts_by_verdict(sessions) -> None:  # type: ignore[no-untyped-def]
    good = publish(sessions, engine_quality("pass", 1.0))
    weak = publish(sessions, engine_quality("degraded", 0.93, (10, 16)))
    bad = publish(sessions, engine_quality("fail", 0.5, (20, 69)))
    unrated = publish(sessions, None)
    queued = new_run(sessions)
    with sessions() as db:
        admin = User(username="root-of-all", role="admin")
        db.add(admin)
        db.flush()

        def ids(**query: str) -> list[int]:
            runs = list_runs(db, admin, state=None, sequence_id=None, limit=100,
                             **{"verdict": None, "sort": "newest", **query})  # fmt: skip
            return [r.id for r in runs if r.id in (good, weak, bad, unrated, queued)]

        assert ids(verdict="degraded") == [weak]
        assert ids(verdict="none") == [queued, unrated]
        assert ids(sort="verdict") == [bad, weak, good, queued, unrated]
        assert ids(sort="coverage") == [bad, weak, good, queued, unrated]
        assert ids(sort="gap") == [bad, weak, good, queued, unrated]
        assert ids(sort="oldest") == [good, weak, bad, unrated, queued]
        stored = db.get(Run, weak)
        assert stored.quality["segments"][0]["frames"] == [10, 16]


def test_earlier_runs_get_their_verdict_from_their_stored_report(sessions, tmp_path: Path):  # type: ignore[no-untyped-def]
    storage = Storage(tmp_path / "storage")
    with_report, without = publish(sessions, None), publish(sessions, None)
    report = tmp_path / "run.json"
    report.write_text(json.dumps({"status": "finished", "quality": engine_quality("fail", 0.6)}))
    key, digest = storage.put_file(report, suffix=".json")
    with sessions() as db:
        for ident in (with_report, without):
            db.get(Run, ident).engine_status = None  # as published before verdicts were stored
        db.add(
            Artifact(
                run_id=with_report,
                attempt=1,
                kind="report",
                filename="run.json",
                media_type="application/json",
                sha256=digest,
                size=1,
                storage_key=key,
            )
        )
        db.commit()
    assert backfill(sessions, storage) == 2
    assert backfill(sessions, storage) == 0  # once
    with sessions() as db:
        rows = {r.id: r for r in db.scalars(select(Run).where(Run.id.in_([with_report, without])))}
    assert rows[with_report].quality_verdict == "fail"
    assert rows[with_report].certified_coverage == 0.6
    assert rows[without].engine_status == "finished" and rows[without].quality_verdict is None


@pytest.mark.parametrize(
    ("verdict", "coverage", "allow", "minimum", "code"),
    [
        ("pass", 1.0, False, None, 0),
        ("degraded", 0.95, False, None, EXIT_DEGRADED),
        ("degraded", 0.95, True, None, 0),
        ("degraded", 0.95, True, 0.95, 0),  # at the limit is enough
        ("degraded", 0.95, True, 0.96, EXIT_FAIL),
        ("pass", 0.995, False, 0.999, EXIT_FAIL),  # below the caller's limit, whatever the verdict
        ("fail", 0.5, True, None, EXIT_FAIL),
        (None, None, False, None, EXIT_FAIL),  # no verdict is no certification
    ],
)
def test_submit_exit_codes(verdict, coverage, allow, minimum, code) -> None:  # type: ignore[no-untyped-def]
    quality = None if verdict is None else {"verdict": verdict, "certified_coverage": coverage}
    got, why = verdict_exit(quality, allow_degraded=allow, min_coverage=minimum)
    assert got == code
    assert (why is None) == (code == 0)


@pytest.mark.parametrize("value", [99.0, -0.1, math.nan])
def test_min_coverage_is_a_fraction(value: float) -> None:
    with pytest.raises(ConfigError, match="--min-coverage"):
        check_min_coverage(value)


def reference(n: int = 10) -> Trajectory:
    stamps = 1_700_000_000.0 + 0.1 * np.arange(n)
    quats = np.tile([0.0, 0.0, 0.0, 1.0], (n, 1))
    return Trajectory(stamps, np.zeros((n, 3)), quats)


def test_a_score_uses_the_certified_poses_unless_told_otherwise() -> None:
    ref = reference()
    certified = ref.timestamps[[0, 1, 2, 7, 8, 9]]
    used, note = ground_truth_poses(ref, certified, "certified")
    assert np.array_equal(used.timestamps, certified)
    assert note == {"frames": "certified", "poses": 6, "total": 10}
    every, note = ground_truth_poses(ref, certified, "all")
    assert len(every) == 10 and note["frames"] == "all"
    unknown, note = ground_truth_poses(ref, None, "certified")
    assert len(unknown) == 10 and note["frames"].startswith("all (")
    with pytest.raises(TrajectoryError, match="no certified frame"):
        ground_truth_poses(ref, np.array([]), "certified")


def test_score_warns_unless_every_pose_was_certified() -> None:
    clean = {"run_id": 3, "frames": "certified", "poses": 10, "total": 10, "verdict": "pass",
             "certified_coverage": 1.0}  # fmt: skip
    assert ground_truth_warning(clean) is None
    weak = {**clean, "poses": 9, "verdict": "degraded", "certified_coverage": 0.9}
    assert ground_truth_warning(weak) == (
        "run 3's ground truth is DEGRADED (90.0 % of its frames certified); scored against 9 of "
        "its 10 poses (the certified ones)"
    )
    assert "has no quality verdict" in ground_truth_warning({**clean, "verdict": None})
