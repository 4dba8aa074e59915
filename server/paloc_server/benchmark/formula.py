"""The score formula a suite states: how a sequence's ATE and coverage become points.

The exponential score rewards small errors steeply and never goes negative, and the coverage
rule gives 0 to a trajectory that skips part of the sequence, so dropping the hard stretches
cannot improve a score. The formula is stored with the suite and shown next to every score.
"""

from __future__ import annotations

import math
from typing import Literal

from pydantic import BaseModel, ConfigDict, Field


class ScoreFormula(BaseModel):
    """``score = 100 * exp(-ATE / scale_m)`` per sequence, 0 below ``min_coverage`` of the
    ground-truth poses matched; the overall score is the mean over the suite's sequences."""

    model_config = ConfigDict(extra="forbid", allow_inf_nan=False)

    kind: Literal["exponential"] = "exponential"
    scale_m: float = Field(default=0.1, gt=0, le=1000, description="ATE scoring 100/e points")
    min_coverage: float = Field(
        default=0.99, ge=0, le=1, description="share of ground-truth poses a trajectory must match"
    )

    def sequence_score(self, ate_rmse: float | None, coverage: float) -> float:
        if ate_rmse is None or coverage < self.min_coverage:
            return 0.0
        return 100.0 * math.exp(-ate_rmse / self.scale_m)

    def overall(self, scores: list[float]) -> float:
        return sum(scores) / len(scores) if scores else 0.0

    def text(self) -> str:
        return (
            f"per sequence 100 * exp(-ATE / {self.scale_m:g} m), 0 when fewer than "
            f"{self.min_coverage * 100:g} % of the ground-truth poses are matched; "
            "overall: the mean over the sequences"
        )
