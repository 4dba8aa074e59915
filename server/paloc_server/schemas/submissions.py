"""Submissions to a benchmark suite, their scores and its leaderboard."""

from __future__ import annotations

from datetime import datetime
from typing import Any

from pydantic import BaseModel, Field

from paloc_server.schemas.base import Request


class SubmissionFromUploads(Request):
    label: str = Field(default="", max_length=255)
    uploads: list[str] = Field(
        min_length=1, max_length=200, description="ids of completed `trajectory` uploads"
    )


class SubmissionOut(BaseModel):
    id: int
    suite_id: int
    label: str
    username: str
    created_at: datetime
    version: int
    evaluator_version: str | None
    score: float | None
    ate_rmse: float | None
    rpe_rmse: float | None
    drift_pct: float | None
    drift_deg_per_m: float | None
    coverage: float | None


class SubmissionDetail(SubmissionOut):
    formula_text: str
    sequences: list[dict[str, Any]] = Field(
        description="per sequence: figures, and the report unless its ground truth is hidden"
    )


class LeaderboardRow(BaseModel):
    rank: int
    label: str
    username: str
    submissions: int = Field(description="submissions of the label the row stands for")
    submission_id: int
    score: float | None
    ate_rmse: float | None
    rpe_rmse: float | None
    drift_pct: float | None
    drift_deg_per_m: float | None
    coverage: float | None
    created_at: datetime


class SubmissionComparison(BaseModel):
    version: int
    a: SubmissionOut
    b: SubmissionOut
    sequences: list[dict[str, Any]]
