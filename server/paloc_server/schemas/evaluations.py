"""Evaluations of a SLAM trajectory against a run, and a sequence's leaderboard."""

from __future__ import annotations

from datetime import datetime
from typing import Any

from pydantic import BaseModel, Field

from paloc_server.schemas.base import ORM


class EvaluationOut(ORM):
    id: int
    owner_id: int
    run_id: int
    label: str
    trajectory_sha256: str
    params: dict[str, Any]
    report: dict[str, Any]
    ate_rmse: float | None
    created_at: datetime


class LeaderboardEntry(BaseModel):
    rank: int
    evaluation_id: int
    run_id: int
    label: str
    ate_rmse: float | None
    rpe_translation_rmse: float | None
    created_at: datetime
    ground_truth_verdict: str | None = Field(
        default=None, description="the quality verdict of the run scored against"
    )
    ground_truth_frames: str | None = Field(
        default=None, description="the ground-truth poses used: certified or all"
    )
